"""Plans the cell can run (issue 12, section 3): every part of a scene grasped and put where it
goes (its bin, or the plate hole that fits it), checked by forward kinematics through the truth.

The rows are picks.json part rows as ``metro pick`` writes them, made here from a known scene
(no vision: the plan is what is under test; tests/cli/test_pick_robot.py runs the whole chain).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.robot.kinematics.ik import TOL_MM
from metro.robot.parts import default_parts
from metro.robot.placements import DEFAULT_BINS, Bin, parse_bins
from metro.robot.plans import (
    LINK_CLEARANCE_MM,
    above_the_plane,
    grip_height_mm,
    plan_cell,
    plan_grasp,
)
from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
from tests.robot.robot_cell import gripper_arm

CAT = default_parts()
HOLE_PERIOD = {"circle": None, "triangle": 120.0, "square": 90.0}
PART_PERIOD = {"M8 nut": 60.0, "M8x40 bolt": 360.0, "M10 washer": None}
UR_HOME = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


@pytest.fixture(scope="module")
def arm():
    return gripper_arm()


def row(pid, cls, x, y, yaw, holes=None, pickable=True, reason=None):
    return {
        "id": pid,
        "class": cls,
        "x_mm": x,
        "y_mm": y,
        "yaw_deg": yaw,
        "pickable": pickable,
        "reason": reason,
        "inside_validity_region": pickable,
        **({"holes": holes} if holes else {}),
    }


def plate_row(pid, x, y, yaw_deg, plate=None, sizes=None):
    """A plate's row with its holes where the catalogue's layout puts them (measured sizes)."""
    plate = plate or CAT.by_name["hole plate"]
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    holes = []
    for k, (hole, (hx, hy)) in enumerate(zip(plate.holes, plate.hole_centres(), strict=True)):
        period = HOLE_PERIOD[hole.shape]
        holes.append(
            {
                "shape": hole.shape,
                "x_mm": x + hx * c - hy * s,
                "y_mm": y + hx * s + hy * c,
                "yaw_deg": None if period is None else (yaw_deg + period / 2) % period - period / 2,
                "size_mm": {"size": hole.size if sizes is None else sizes[k]},
            }
        )
    return row(pid, plate.name, x, y, yaw_deg, holes)


SCENE = [
    row("p1", "M8 nut", 40.0, 60.0, 5.0),
    plate_row("p2", 175.0, 60.0, 20.0),
    row("p3", "red sphere", 60.0, 160.0, None),
    row("p4", "blue triangular prism", 230.0, 165.0, 47.0),
    row("p5", "yellow hexagonal prism", 300.0, 170.0, 10.0),
    row("p6", "green cube", 140.0, 170.0, 32.9),
    row("p7", "M8x40 bolt", 250.0, 120.0, 114.6),
    row("p8", "M10 washer", 100.0, 200.0, None),
    row("p9", "unknown", 20.0, 20.0, None, pickable=False, reason="touching or overlapping parts"),
]


def world_pose(arm, joints, T_base_world=DEFAULT_T_BASE_WORLD) -> RigidTransform:
    """Where the joints really put the TCP, in the world frame (the truth's base)."""
    return T_base_world.inv() * arm.forward(joints)


def yaw_of(T: RigidTransform) -> float:
    x = T.rotation.apply([1.0, 0.0, 0.0])
    return math.degrees(math.atan2(x[1], x[0]))


def wrapped(a: float, period: float | None) -> float:
    if period is None:
        return 0.0
    return (a + period / 2) % period - period / 2


@pytest.fixture(scope="module")
def plans(arm):
    return {p.part_id: p for p in plan_cell(SCENE, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS)}


def test_every_known_part_is_grasped_where_it_lies_tool_down(arm, plans):
    for r in SCENE:
        plan = plans[r["id"]]
        if r["class"] in ("unknown", "hole plate"):
            continue
        assert plan.pickable, plan.reason
        T = world_pose(arm, plan.grasp.grasp.joints_rad)
        z = grip_height_mm(CAT.by_name[r["class"]])
        np.testing.assert_allclose(T.translation, [r["x_mm"], r["y_mm"], z], atol=TOL_MM)
        np.testing.assert_allclose(T.rotation.apply([0, 0, 1]), [0, 0, -1], atol=1e-9)
        if r["yaw_deg"] is not None:  # the part's yaw modulo its grip's symmetry
            period = {"M8x40 bolt": 180.0}.get(r["class"], PART_PERIOD.get(r["class"]))
            period = period or {"tri": 120.0, "cub": 90.0, "hex": 60.0}[r["class"].split()[1][:3]]
            assert abs(wrapped(yaw_of(T) - r["yaw_deg"], period)) < 1e-7
        for w, dz in zip(plan.waypoints[:3], (100.0, 0.0, 100.0), strict=True):  # straight down
            np.testing.assert_allclose(
                world_pose(arm, w.joints_rad).translation, [r["x_mm"], r["y_mm"], z + dz], atol=1e-6
            )


def test_solids_go_into_the_hole_of_their_shape_turned_to_fit(arm, plans):
    plate = SCENE[1]
    expected = {"p3": 0, "p4": 1, "p6": 2}  # sphere: circle, triangle prism, cube: square
    for pid, k in expected.items():
        plan, r = plans[pid], next(r for r in SCENE if r["id"] == pid)
        hole = plate["holes"][k]
        assert plan.target["to"] == "hole" and plan.target["plate"] == "p2"
        assert plan.target["hole"] == k + 1 and plan.target["shape"] == hole["shape"]
        assert plan.target["clearance_mm"] == pytest.approx(1.0)
        put = world_pose(arm, plan.place_waypoints[1].joints_rad)
        grip = world_pose(arm, plan.grasp.grasp.joints_rad)
        np.testing.assert_allclose(put.translation[:2], [hole["x_mm"], hole["y_mm"]], atol=1e-6)
        assert put.translation[2] == pytest.approx(grip.translation[2], abs=1e-6)  # on the plane
        if hole["yaw_deg"] is not None:
            # the solid turns with the gripper: its yaw at the hole is the hole's
            solid_yaw_after = r["yaw_deg"] + (yaw_of(put) - yaw_of(grip))
            period = HOLE_PERIOD[hole["shape"]]
            assert abs(wrapped(solid_yaw_after - hole["yaw_deg"], period)) < 1e-7


def test_a_solid_no_hole_fits_goes_to_its_bin_and_says_why(plans):
    hexagon = plans["p5"]
    assert hexagon.pickable and hexagon.target == {
        "to": "bin",
        "bin": "yellow solids",
        "spot": 1,
        "spots": 5,
        "round": 1,
    }
    assert "no hole takes a hex prism" in hexagon.note
    for pid, name in (("p1", "nuts"), ("p7", "bolts"), ("p8", "washers")):
        assert plans[pid].target == {"to": "bin", "bin": name, "spot": 1, "spots": 1, "round": 1}


def test_bins_are_reached_at_their_point(arm, plans):
    bins = {b.name: b for b in DEFAULT_BINS}
    for plan in plans.values():
        if plan.pickable and plan.target["to"] == "bin":
            put = world_pose(arm, plan.place_waypoints[1].joints_rad)
            spot, _k, _round = bins[plan.target["bin"]].drop_mm(plan.target["spot"] - 1)
            np.testing.assert_allclose(put.translation, spot, atol=1e-6)


def test_the_plate_and_unknown_parts_are_not_picked(plans):
    assert not plans["p2"].pickable and "assembly plate" in plans["p2"].reason
    assert not plans["p9"].pickable and plans["p9"].reason == "touching or overlapping parts"


def test_twin_a_hole_too_small_is_not_forced(arm):
    """The wrong model: a plate whose triangle hole (measured 24 mm) is smaller than the prism."""
    scene = [plate_row("p1", 175.0, 60.0, 20.0, sizes=[26.0, 24.0, 29.5]), SCENE[3], SCENE[5]]
    got = {p.part_id: p for p in plan_cell(scene, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS)}
    prism, cube = got["p4"], got["p6"]
    assert prism.target["to"] == "bin" and prism.target["bin"] == "blue solids"
    assert "no triangle hole fits a 25 mm tri prism" in prism.note
    # 29.5 mm leaves 4.5 mm: more than the 3 mm a fit allows, another part's hole
    assert cube.target["to"] == "bin" and "no square hole fits" in cube.note


def test_a_hole_takes_one_solid(arm):
    scene = [SCENE[1], SCENE[5], row("p7", "red cube", 300.0, 200.0, 0.0)]
    got = {p.part_id: p for p in plan_cell(scene, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS)}
    assert got["p6"].target["to"] == "hole"
    assert got["p7"].target["bin"] == "red solids" and got["p7"].target["spot"] == 1
    assert "already filled" in got["p7"].note


def test_a_part_no_bin_takes_is_not_picked(arm):
    bins = (Bin("nuts", (25.0, -60.0, 40.0), kinds=("nut",)),)
    got = plan_cell([SCENE[6], SCENE[0]], CAT, arm, DEFAULT_T_BASE_WORLD, bins)
    assert not got[0].pickable and got[0].reason == "no bin takes a 'M8x40 bolt'"
    assert got[1].pickable


def test_each_plan_starts_nearest_where_the_last_ended(arm, plans):
    done = [p for p in plans.values() if p.pickable]
    for before, after in zip(done, done[1:], strict=False):
        end = before.waypoints[-1].joints_rad
        T = after.waypoints[0].T_base_tcp
        from metro.robot.kinematics import solve

        nearest = solve(arm, T, end, refuse=above_the_plane(arm, DEFAULT_T_BASE_WORLD))
        motion = np.sum((after.waypoints[0].joints_rad - end) ** 2)
        assert motion <= np.sum((nearest.joints_rad - end) ** 2) + 1e-9


def test_links_stay_above_the_plane_and_the_twin_without_the_check_does_not(arm):
    """From UR's usual home the nearest solution for a part at +x has its elbow in the table."""
    kw = dict(symmetry_deg=60.0, near_rad=UR_HOME)
    args = (arm, DEFAULT_T_BASE_WORLD, "p", "M8 nut", 100.0, 80.0, 3.4, 0.2)
    T_world_base = DEFAULT_T_BASE_WORLD.inv()

    def lowest(plan):
        return min(
            T_world_base.apply(np.array([f[:3, 3] for f in arm.link_frames(w.joints_rad)[2:-1]]))[
                :, 2
            ].min()
            for w in plan.waypoints
        )

    unchecked = plan_grasp(*args, **kw)
    assert unchecked.pickable and lowest(unchecked) < 0.0  # below the work plane
    checked = plan_grasp(*args, **kw, refuse=above_the_plane(arm, DEFAULT_T_BASE_WORLD))
    assert checked.pickable and lowest(checked) >= LINK_CLEARANCE_MM


def test_twin_a_wrong_base_misses_the_part(arm):
    """Planned with a robot base 0.5 deg off, the real arm misses the part by millimetres."""
    wrong = DEFAULT_T_BASE_WORLD * RigidTransform.from_rotation(
        Rotation.from_euler("z", 0.5, degrees=True)
    )
    plan = plan_cell([SCENE[0]], CAT, arm, wrong, DEFAULT_BINS)[0]
    T = world_pose(arm, plan.grasp.grasp.joints_rad)
    assert np.hypot(T.translation[0] - 40.0, T.translation[1] - 60.0) > 0.3


def test_unreachable_parts_keep_the_reason(arm):
    far = plan_cell([row("p1", "M8 nut", 3000.0, 0.0, 0.0)], CAT, arm, DEFAULT_T_BASE_WORLD, ())
    # no bin takes it either, but reach is asked only of parts that have a place
    assert not far[0].pickable and far[0].reason == "no bin takes a 'M8 nut'"
    far = plan_cell(
        [row("p1", "M8 nut", 3000.0, 0.0, 0.0)], CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS
    )
    assert not far[0].pickable and far[0].reason.startswith("robot: approach: UR5e cannot reach")
    far_bin = (Bin("nuts", (3000.0, 0.0, 40.0), kinds=("nut",)),)
    got = plan_cell([SCENE[0]], CAT, arm, DEFAULT_T_BASE_WORLD, far_bin)[0]
    assert not got.pickable and got.reason.startswith("robot: its bin: place_approach: UR5e")


def test_row_fields_are_json_ready(plans):
    import json

    fields = plans["p4"].row_fields()
    assert json.loads(json.dumps(fields)) == fields
    assert fields["place"]["to"] == "hole" and len(fields["joints_rad"]) == 6
    assert [w["name"] for w in fields["grasp"]["waypoints"]] == ["approach", "grasp", "retreat"]
    assert plans["p9"].row_fields() == {
        "pickable": False,
        "reason": "touching or overlapping parts",
    }


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[bin]]\nname = "a"\nxyz_mm = [0, 0]\nkinds = ["nut"]\n', r"line 3: .*xyz_mm must be"),
        ('[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\n', r"line 1: .*give kinds, classes"),
        ('[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\nkinds = ["bolts"]\n', r"unknown kind 'bolts'"),
        ('[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\nclasses = ["M9 nut"]\n', r"no part 'M9 nut'"),
        ('[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\ncolor = ["red"]\n', r"line 4: .*unknown key"),
        ('[bins]\nname = "a"\n', r"unknown key 'bins'"),
        (
            '[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\nkinds = ["nut"]\ninner_mm = [40, -1]\n',
            r"line 5: .*inner_mm must be \[x, y\], two positive",
        ),
        (
            '[[bin]]\nname = "a"\nxyz_mm = [0, 0, 1]\nkinds = ["nut"]\nspot_mm = 50\n',
            r"line 5: .*spot_mm must be .* at most the bin's inner sides \(44 x 44 mm\)",
        ),
    ],
)
def test_a_bad_bins_file_is_refused_by_line(text, message):
    from metro.errors import InputError

    with pytest.raises(InputError, match=message):
        parse_bins(text, "bins.toml", CAT)


def _footprint_mm(part) -> float:
    """A solid's largest width at any yaw (its circumscribed circle's diameter), mm."""
    import math

    return {
        "sphere": part.size,
        "cube": part.size * math.sqrt(2),
        "tri_prism": part.size * 2 / math.sqrt(3),
        "hex_prism": part.size * 2 / math.sqrt(3),
    }[part.shape]


def _spots_clear(b: Bin, footprint_mm: float) -> bool:
    """Every spot's footprint inside the bin's inner area, and the spots that far apart."""
    xy = np.asarray(b.spots_mm())
    centre, half = np.asarray(b.xyz_mm[:2]), np.asarray(b.inner_mm) / 2
    inside = np.all(np.abs(xy - centre) + footprint_mm / 2 <= half + 1e-9)
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(xy), 1)]
    return bool(inside and np.all(gaps >= footprint_mm - 1e-9))


def test_the_solids_bins_have_five_spots_clear_of_the_walls_and_of_each_other():
    """The default solids' bins: five spots each, inside the bin, apart by the widest solid."""
    widest = max(_footprint_mm(p) for p in CAT.parts if p.kind == "solid")
    for b in DEFAULT_BINS:
        if b.kinds == ("solid",):
            assert len(b.spots_mm()) == 5 and _spots_clear(b, widest), b


@pytest.mark.slow
def test_each_part_a_bin_takes_is_dropped_at_its_own_spot(arm):
    """Planned: five blue prisms into their bin, one spot each, the sixth back at the first."""
    scene = [row(f"p{k}", "blue triangular prism", 40.0 + 50 * k, 100.0, 10.0) for k in range(6)]
    plans = plan_cell(scene, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS)
    assert all(p.pickable for p in plans), [p.reason for p in plans]
    assert [(p.target["spot"], p.target["round"]) for p in plans] == [
        (1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (1, 2)
    ]  # fmt: skip
    put = [world_pose(arm, p.place_waypoints[1].joints_rad).translation for p in plans]
    blue = next(b for b in DEFAULT_BINS if b.name == "blue solids")
    np.testing.assert_allclose([q[:2] for q in put[:5]], blue.spots_mm(), atol=1e-6)
    np.testing.assert_allclose(put[5], put[0], atol=1e-6)


def test_twin_a_bin_one_spot_wide_drops_every_part_at_the_same_spot():
    """The wrong model: the old one-spot bin, or a pitch below a cube's width, is not clear."""
    cube = _footprint_mm(CAT.by_name["blue cube"])
    one = Bin("one", (0.0, 0.0, 40.0), kinds=("solid",))
    assert one.drop_mm(0)[0] == one.drop_mm(3)[0] and one.drop_mm(3)[1:] == (1, 4)
    tight = Bin("tight", (0.0, 0.0, 40.0), kinds=("solid",), inner_mm=(44.0, 200.0), spot_mm=30.0)
    assert len(tight.spots_mm()) == 6 and not _spots_clear(tight, cube)
    wide = Bin("wide", (0.0, 0.0, 40.0), kinds=("solid",), inner_mm=(90.0, 90.0), spot_mm=44.0)
    assert len(wide.spots_mm()) == 4 and _spots_clear(wide, cube)


def test_a_bins_file_gives_a_bins_size_and_spots():
    text = (
        '[[bin]]\nname = "wide"\nxyz_mm = [10, 20, 40]\nkinds = ["solid"]\n'
        "inner_mm = [90, 90]\nspot_mm = 44\n"
    )
    (b,) = parse_bins(text, "bins.toml", CAT)
    assert b.inner_mm == (90.0, 90.0) and b.spot_mm == 44.0
    assert b.spots_mm() == ((-12.0, 42.0), (32.0, 42.0), (-12.0, -2.0), (32.0, -2.0))


def test_a_bins_file_is_read_in_order():
    text = (
        '[[bin]]\nname = "M8 nuts"\nxyz_mm = [1, 2, 3]\nclasses = ["M8 nut"]\n\n'
        '[[bin]]\nname = "other nuts"\nxyz_mm = [4, 5, 6]\nkinds = ["nut"]\n'
    )
    bins = parse_bins(text, "bins.toml", CAT)
    from metro.robot.placements import bin_for

    assert bin_for(CAT.by_name["M8 nut"], bins).name == "M8 nuts"
    assert bin_for(CAT.by_name["M6 nut"], bins).name == "other nuts"
    assert bin_for(CAT.by_name["M6 washer"], bins) is None


def lowest_on_the_move(arm, q0, q1, samples=64):
    """The lowest DH frame origin (elbow to wrist) over the plane on the joint line q0 -> q1."""
    row_z = DEFAULT_T_BASE_WORLD.inv().as_matrix()[2]
    return min(
        float(row_z @ f[:, 3])
        for t in np.linspace(0, 1, samples + 1)[1:]
        for f in arm.link_frames(q0 + t * (q1 - q0))[2:-1]
    )


def test_the_joint_move_to_the_approach_stays_above_the_plane_and_its_twin_does_not(arm):
    """From this start the nearest approach is clear of the plane, but movej's straight joint
    line there sweeps a link through it; the plan takes another branch."""
    from metro.robot.kinematics import solve
    from metro.robot.plans import plan_tool_down, tool_down

    start = np.radians([78.2, -5.6, 179.8, 99.4, 119.0, -86.6])
    refuse = above_the_plane(arm, DEFAULT_T_BASE_WORLD)
    assert refuse(start) is None  # the start itself is clear
    above = DEFAULT_T_BASE_WORLD * RigidTransform.from_translation([0, 0, 100])
    nearest = solve(arm, above * tool_down(100, 80, 3.4, 0.0), start, refuse=refuse)
    assert lowest_on_the_move(arm, start, nearest.joints_rad) < 0.0  # the twin: through the table
    _, waypoints = plan_tool_down(
        arm, DEFAULT_T_BASE_WORLD, 100, 80, 3.4, [0.0], start, ("a", "g", "r"), (100, 100), refuse
    )
    assert lowest_on_the_move(arm, start, waypoints[0].joints_rad) >= LINK_CLEARANCE_MM
