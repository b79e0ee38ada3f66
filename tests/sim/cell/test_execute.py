"""Plans executed in physics (issue 12, section 4): the arm's servos driven through the plans of
``metro.robot.plans.plan_cell`` in the MuJoCo cell, each part held by suction and dropped in its
bin; at the grasp the TCP is measured against the part's true pose.

The plans are made from the truth (no vision: the camera's share is measured elsewhere), so what
is left is control and contact: the servos settle on the joints, and the parts rest on the plate
within a few micrometres of where they were put.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.robot.parts import default_parts
from metro.robot.placements import DEFAULT_BINS
from metro.robot.plans import plan_cell
from metro.sim.cell.execute import PhysicsCell, execute_plans, plan_waypoints
from metro.sim.cell.scene import CellPart, CellSpec
from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
from tests.robot.robot_cell import gripper_arm

CAT = default_parts()
UR_HOME = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
#: (class, x mm, y mm, yaw deg): a part of each kind the bins take, spread over the plate.
SCENE = [
    ("M8 nut", 100.0, 80.0, 10.0),
    ("M10x50 bolt", 200.0, 150.0, -30.0),
    ("M10 washer", 250.0, 60.0, 0.0),
    ("red cube", 60.0, 170.0, 20.0),
]
#: Control and contact: servos settled to 1e-7 rad, parts resting within 3 um of their pose.
TOL_CONTROL_MM = 0.01
TOL_YAW_DEG = 0.001


def scene():
    parts, rows = [], []
    for k, (name, x, y, yaw) in enumerate(SCENE):
        pose = RigidTransform.from_components([x, y, 0.0], Rotation.from_euler("z", yaw, True))
        parts.append(CellPart(CAT.by_name[name], pose))
        rows.append(
            {"id": f"p{k + 1}", "class": name, "x_mm": x, "y_mm": y, "yaw_deg": yaw,
             "pickable": True, "reason": None, "inside_validity_region": True}
        )  # fmt: skip
    return tuple(parts), rows


def run(T_base_world_planned):
    """Plan with ``T_base_world_planned``; execute in the cell whose base is the true one."""
    arm = gripper_arm()
    parts, rows = scene()
    plans = plan_cell(rows, CAT, arm, T_base_world_planned, DEFAULT_BINS, home_rad=UR_HOME)
    assert all(p.pickable for p in plans)
    cell = PhysicsCell(CellSpec(arm, DEFAULT_T_BASE_WORLD.inv(), parts, DEFAULT_BINS), UR_HOME)
    return execute_plans(cell, plans, {r["id"]: k for k, r in enumerate(rows)}, CAT)


@pytest.mark.slow
def test_each_part_is_grasped_where_it_is_and_ends_in_its_bin(mujoco):
    runs = run(DEFAULT_T_BASE_WORLD)
    for r in runs:
        assert r.executed and r.in_target, r
        assert np.linalg.norm(r.grasp_error_mm) < TOL_CONTROL_MM, r
        assert r.yaw_error_deg is None or abs(r.yaw_error_deg) < TOL_YAW_DEG, r
    assert [r.target for r in runs] == ["bin nuts", "bin bolts", "bin washers", "bin red solids"]
    assert runs[2].yaw_error_deg is None  # a washer: any yaw


@pytest.mark.slow
def test_twin_a_plan_made_with_a_base_2_mm_off_misses_by_those_2_mm(mujoco):
    shift = np.array([2.0, 0.0, 0.0])  # the base frame's x
    runs = run(RigidTransform.from_translation(shift) * DEFAULT_T_BASE_WORLD)
    # the arm goes to the base point T'(w) = T(w) + shift, which is the world point
    # w + R_world_base shift: the miss is the shift, seen in the world
    expected = DEFAULT_T_BASE_WORLD.inv().rotation.apply(shift)
    for r in runs:
        np.testing.assert_allclose(r.grasp_error_mm, expected, atol=TOL_CONTROL_MM)
        assert abs(np.linalg.norm(r.grasp_error_mm) - 2.0) < TOL_CONTROL_MM


def test_plan_waypoints_reads_picks_json_rows():
    row = {
        "pickable": True,
        "grasp": {"waypoints": [{"name": "grasp", "joints_rad": [0.1] * 6}]},
        "place": {"waypoints": [{"name": "place", "joints_rad": [0.2] * 6}]},
    }
    names = [name for name, _q in plan_waypoints(row)]
    assert names == ["grasp", "place"]
    assert plan_waypoints({"pickable": False, "reason": "unreachable"}) == []


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seen_off_mm", "seen_turned_deg"),
    [(0.0, 0.0), (2.0, 0.0), (0.0, 5.0)],
    ids=["seen-true", "twin-seen-2mm-off", "twin-seen-turned-5deg"],
)
def test_solids_go_into_the_holes_of_a_plate_turned_to_fit(mujoco, seen_off_mm, seen_turned_deg):
    """The dissertation's second system: a sphere, a cube and a triangular prism planned into
    the circle, square and triangle of a plate turned 20 deg. The plate is visual only in MuJoCo
    (a hull would fill its holes): each solid stands on the plane in its hole's footprint,
    checked against the true hole (its footprint inside it: place and turn). The twins: seen
    2 mm off (more than half the 1 mm clearance), or turned 5 deg (a 25 mm cube fits a 26 mm
    square turned by at most 2.3 deg; the sphere has no turn to get wrong)."""
    from tests.robot.test_cell_plans import plate_row, row

    rows = [
        plate_row("p1", 175.0, 60.0, 20.0),
        row("p2", "red sphere", 60.0, 160.0, None),
        row("p3", "green cube", 140.0, 170.0, 32.9),
        row("p4", "blue triangular prism", 230.0, 165.0, 47.0),
    ]
    parts = []
    for r in rows:
        yaw = 0.0 if r["yaw_deg"] is None else r["yaw_deg"]
        pose = RigidTransform.from_components(
            [r["x_mm"], r["y_mm"], 0.0], Rotation.from_euler("z", yaw, True)
        )
        parts.append(CellPart(CAT.by_name[r["class"]], pose))
    arm = gripper_arm()
    # the twin: the camera saw each solid 2 mm off in x (a base error would not do: a constant
    # shift of the base cancels between the grasp and the place, but for the turn in between)
    seen = [{**r, "x_mm": r["x_mm"] + seen_off_mm} if k else r for k, r in enumerate(rows)]
    for r in seen[1:]:
        if r["yaw_deg"] is not None:
            r["yaw_deg"] += seen_turned_deg
    plans = plan_cell(seen, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS, home_rad=UR_HOME)
    cell = PhysicsCell(
        CellSpec(arm, DEFAULT_T_BASE_WORLD.inv(), tuple(parts), DEFAULT_BINS), UR_HOME
    )
    runs = execute_plans(cell, plans, {r["id"]: k for k, r in enumerate(rows)}, CAT)
    assert not runs[0].executed and "assembly plate" in runs[0].reason
    holes = {h["shape"]: h for h in rows[0]["holes"]}
    for r, shape in zip(runs[1:], ("circle", "square", "triangle"), strict=True):
        assert r.executed and r.target.endswith("of p1"), r
        if seen_off_mm:  # the twin: 2 mm off is more than half a 1 mm clearance: no fit
            assert not r.in_target, r
            continue
        if seen_turned_deg and shape != "circle":  # the twin: centred but turned: no fit
            assert not r.in_target and abs(r.hole_yaw_error_deg) > 4.9, r
            continue
        assert r.in_target, r
        if shape != "circle":
            assert abs(r.hole_yaw_error_deg) < 0.1, r
        hole = holes[shape]
        # it fits: off the hole's centre by less than half the clearance (26 mm holes, 25 mm
        # solids; measured 0.002 - 0.06 mm: the release)
        clearance = hole["size_mm"]["size"] - CAT.by_name[r.part_class].size
        assert np.hypot(r.final_mm[0] - hole["x_mm"], r.final_mm[1] - hole["y_mm"]) < clearance / 2
        if hole["yaw_deg"] is not None:  # turned to fit, modulo the hole's symmetry
            period = {"square": 90.0, "triangle": 120.0}[shape]
            off = (r.final_yaw_deg - hole["yaw_deg"] + period / 2) % period - period / 2
            assert abs(off) < 0.1, (r, hole)


@pytest.mark.slow
@pytest.mark.parametrize("wall_mm", [None, 12.0], ids=["solids-bin", "twin-12mm-walls"])
def test_solids_dropped_onto_each_other_stay_in_their_bin(mujoco, monkeypatch, wall_mm):
    """A yellow hexagonal prism, then a yellow sphere and a yellow triangular prism, into the
    yellow bin made one spot wide (a full bin's spots wrap around so): the sphere lands on the
    prism (its centre 37.5 mm up) and must not roll out. The twin: with the metal bins' 12 mm
    walls it rolls over them (``metro simulate`` seed 1 lost a sphere off the table so)."""
    import dataclasses

    import metro.sim.cell.scene as scene_module

    bins = tuple(
        dataclasses.replace(
            b, xyz_mm=(b.xyz_mm[0], -60.0, b.xyz_mm[2]), inner_mm=(44.0, 44.0), spot_mm=None
        )
        if b.name == "yellow solids"
        else b
        for b in DEFAULT_BINS
    )

    if wall_mm is not None:
        monkeypatch.setattr(scene_module, "BIN_WALL_SOLIDS_MM", wall_mm)
    names = [
        ("yellow hexagonal prism", 120.0, 120.0, 0.0),
        ("yellow sphere", 200.0, 120.0, 0.0),
        ("yellow triangular prism", 260.0, 100.0, 15.0),
    ]
    parts, rows = [], []
    for k, (name, x, y, yaw) in enumerate(names):
        pose = RigidTransform.from_components([x, y, 0.0], Rotation.from_euler("z", yaw, True))
        parts.append(CellPart(CAT.by_name[name], pose))
        rows.append(
            {"id": f"p{k + 1}", "class": name, "x_mm": x, "y_mm": y, "yaw_deg": yaw,
             "pickable": True, "reason": None, "inside_validity_region": True}
        )  # fmt: skip
    arm = gripper_arm()
    plans = plan_cell(rows, CAT, arm, DEFAULT_T_BASE_WORLD, bins, home_rad=UR_HOME)
    assert [(p.target["spot"], p.target["round"]) for p in plans] == [(1, 1), (1, 2), (1, 3)]
    cell = PhysicsCell(CellSpec(arm, DEFAULT_T_BASE_WORLD.inv(), tuple(parts), bins), UR_HOME)
    runs = execute_plans(cell, plans, {r["id"]: k for k, r in enumerate(rows)}, CAT)
    assert [r.target for r in runs] == ["bin yellow solids"] * 3
    if wall_mm is None:
        assert all(r.in_target for r in runs), runs
    else:
        assert not runs[1].in_target, runs[1]
