"""Grasp plans: where the arm goes for a part the camera located (issue 12, section 3: the model).

A part located by ``metro pick`` (footprint centre ``x_mm, y_mm`` and ``yaw_deg`` in the world
frame) is grasped with the tool straight down (the TCP's z along world -z), its x axis along the
part's yaw, at a height above the plane from the catalogue; the arm comes down from an approach
point above it and leaves to a retreat point. Each waypoint is mapped into the robot's base frame
by the verified ``T_base_world`` and solved by the arm's inverse kinematics, each nearest the one
before (the first nearest the current joints). A part that cannot be planned is kept, with
``pickable: false`` and the reason (outside the verified region, unreachable, a joint limit, only
singular) — never dropped silently.

For a part with n-fold symmetry (a nut: 60 deg, a square: 90 deg, a triangle: 120 deg; a circle:
any) every equivalent yaw grips it alike; the one whose grasp needs the least joint motion from
the current joints is chosen.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import RigidTransform, Rotation

from metro.robot.kinematics import Arm, KinematicsError, solve

if TYPE_CHECKING:
    from metro.robot.parts import Catalogue, Part
    from metro.robot.placements import Bin

#: Default heights of the approach and the retreat above the grasp, mm.
APPROACH_MM = 100.0
RETREAT_MM = 100.0
#: The arm's joint origins from the elbow on (DH frames 2 .. n-1) must stay this far above the
#: work plane at every waypoint (mm): about a UR5e link's radius and some room.
LINK_CLEARANCE_MM = 50.0
#: Equivalent yaws tried for a part that looks the same at any yaw (a circle), deg apart.
ANY_YAW_STEP_DEG = 30.0


@dataclass(frozen=True, eq=False)
class Waypoint:
    """One pose of a plan: the TCP in the base frame and the joints that reach it."""

    name: str  # "approach" | "grasp" | "retreat"
    T_base_tcp: RigidTransform
    joints_rad: np.ndarray
    branch: str

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "base_mm": self.T_base_tcp.translation.tolist(),
            "rotvec_rad": self.T_base_tcp.rotation.as_rotvec().tolist(),
            "joints_rad": np.asarray(self.joints_rad, dtype=float).tolist(),
            "branch": self.branch,
        }


@dataclass(frozen=True, eq=False)
class GraspPlan:
    """The plan for one part: its grasp pose and the waypoints, or why there is none."""

    part_id: str
    part_class: str
    T_world_grasp: RigidTransform
    pickable: bool
    reason: str | None = None
    waypoints: tuple[Waypoint, ...] = ()

    @property
    def grasp(self) -> Waypoint | None:
        return next((w for w in self.waypoints if w.name == "grasp"), None)

    def to_dict(self) -> dict:
        grasp = self.grasp
        yaw = self.T_world_grasp.rotation.as_euler("ZYX")[0]
        return {
            "id": self.part_id,
            "class": self.part_class,
            "pickable": self.pickable,
            "reason": self.reason,
            "grasp_world_mm": self.T_world_grasp.translation.tolist(),
            "grasp_yaw_deg": float(np.degrees(yaw)),
            "base_mm": None if grasp is None else grasp.T_base_tcp.translation.tolist(),
            "joints_rad": None if grasp is None else np.asarray(grasp.joints_rad).tolist(),
            "waypoints": [w.to_dict() for w in self.waypoints],
        }


def tool_down(x_mm: float, y_mm: float, z_mm: float, yaw_rad: float) -> RigidTransform:
    """``T_world_tcp`` with the tool's z straight down and its x along ``yaw`` (world frame).

    >>> T = tool_down(10.0, 20.0, 5.0, np.pi / 2)
    >>> np.round(T.rotation.apply([[1, 0, 0], [0, 0, 1]]), 12) + 0.0
    array([[ 0.,  1.,  0.],
           [ 0.,  0., -1.]])
    """
    R = Rotation.from_euler("z", yaw_rad) * Rotation.from_euler("x", np.pi)
    return RigidTransform.from_components([x_mm, y_mm, z_mm], R)


def _equivalent_yaws(yaw_rad: float | None, symmetry_deg: float | None) -> np.ndarray:
    if yaw_rad is None or symmetry_deg is None:  # a circle, or no yaw: any will do
        base = 0.0 if yaw_rad is None else yaw_rad
        step = np.radians(ANY_YAW_STEP_DEG if symmetry_deg is None else symmetry_deg)
    else:
        base, step = yaw_rad, np.radians(symmetry_deg)
    n = max(1, int(round(2 * np.pi / step)))
    return base + step * np.arange(n)


def grip_height_mm(part: Part) -> float:
    """The TCP's height above the plane when the gripper holds ``part`` as it rests, mm.

    A parallel gripper closes on the middle of the part's sides: half its resting height for a
    nut, washer, cube or prism, the centre of a sphere, and for a bolt (resting tilted on a head
    flat and its shank end, ``metro.robot.parts.bolt_rest_tilt``) the height of its axis at the
    footprint centre metro pick reports (halfway from the shank end to the head's end face:
    on the shank, since the head is shorter than the shank).

    >>> from metro.robot.parts import default_parts
    >>> grip_height_mm(default_parts().by_name["M8 nut"])
    3.4
    """
    if part.kind == "bolt":
        t = part.axis_tilt_rad
        return float(part.shank_diameter / 2 * np.cos(t) + part.total_length / 2 * np.sin(t))
    if part.kind == "solid" and part.shape == "sphere":
        return float(part.size / 2)
    return float(part.resting_height / 2)


#: The symmetry of a part's grip (deg; None: any yaw), by the footprint's symmetry order.
def grip_symmetry_deg(part: Part) -> float | None:
    """The yaw period under which the gripper holds ``part`` alike (None: any yaw).

    A polygon's own symmetry (nut and hexagonal prism 60, cube 90, triangular prism 120); a
    circle any; a bolt 180 (the jaws close across its shank either way round; where the head
    points does not matter in a bin).
    """
    if part.kind == "washer" or (part.kind == "solid" and part.shape == "sphere"):
        return None
    if part.kind == "nut":
        return 60.0
    if part.kind == "solid":
        return {"cube": 90.0, "hex_prism": 60.0, "tri_prism": 120.0}[part.shape]
    return 180.0


def above_the_plane(
    arm: Arm,
    T_base_world: RigidTransform,
    plane_z_mm: float = 0.0,
    clearance_mm: float = LINK_CLEARANCE_MM,
) -> Callable[[np.ndarray], str | None]:
    """A ``refuse`` for :func:`~metro.robot.kinematics.solve`: joints whose links dip toward the
    work plane (the world's ``z = plane_z_mm``) are refused, with the reason.

    The DH frames' origins from the elbow to the wrist (frames 2 .. n-1; the flange and the tool
    come down to the part by design) must be ``clearance_mm`` above the plane. Only the
    waypoints are checked, not the motion between them.
    """
    row_z = T_base_world.inv().as_matrix()[2]  # world z of a base point p: row_z . (p, 1)

    def refuse(joints_rad) -> str | None:
        frames = arm.link_frames(joints_rad)[2:-1]
        low = min(float(row_z @ f[:, 3]) for f in frames) - plane_z_mm
        if low < clearance_mm:
            return (
                f"a link would come {low:.0f} mm from the work plane (at least "
                f"{clearance_mm:g} mm kept)"
            )
        return None

    return refuse


#: Points checked along each joint move (``movej`` interpolates the joints linearly).
PATH_SAMPLES = 32


def along_the_move(
    refuse: Callable[[np.ndarray], str | None] | None, q_from: ArrayLike
) -> Callable[[np.ndarray], str | None] | None:
    """``refuse`` for a waypoint reached from ``q_from`` by a joint move: the waypoint, and the
    joints on the straight line there (``PATH_SAMPLES`` points) — where ``movej`` takes the arm.

    For a ``movel`` (the straight TCP line down to a grasp and up) the joints' line is an
    approximation of the path; over 100 mm tool-down moves the two differ by little.
    """
    if refuse is None:
        return None
    q_from = np.asarray(q_from, dtype=float)
    steps = np.linspace(0.0, 1.0, PATH_SAMPLES + 1)[1:-1]

    def check(joints_rad) -> str | None:
        why = refuse(joints_rad)
        if why:
            return why
        for t in steps:
            why = refuse(q_from + t * (joints_rad - q_from))
            if why:
                return f"on the joint move there {why}"
        return None

    return check


def plan_tool_down(
    arm: Arm,
    T_base_world: RigidTransform,
    x_mm: float,
    y_mm: float,
    z_mm: float,
    yaws_rad: ArrayLike,
    near_rad: ArrayLike,
    names: tuple[str, str, str],
    above_mm: tuple[float, float],
    refuse: Callable[[np.ndarray], str | None] | None = None,
) -> tuple[RigidTransform, tuple[Waypoint, ...]]:
    """Come down to a tool-down pose, and leave it: three waypoints, solved each nearest the last.

    Of the equivalent ``yaws_rad`` the one whose first waypoint needs the least summed squared
    joint motion from ``near_rad`` is kept. ``names`` are the three waypoints' (above, at,
    above again), ``above_mm`` the heights of the first and the last above the pose; ``refuse``
    (e.g. :func:`above_the_plane`) is asked of each waypoint and of the joint move to it
    (:func:`along_the_move`), the first from ``near_rad``.

    Raises
    ------
    KinematicsError
        No yaw can be planned: the first yaw's reason, with the waypoint that failed.
    """
    near = np.asarray(near_rad, dtype=float)
    reasons: dict[int, KinematicsError] = {}
    starts = []  # (motion to the first waypoint, yaw's index, its poses, the first waypoint)
    for k, yaw in enumerate(np.atleast_1d(yaws_rad)):
        T_world = tool_down(x_mm, y_mm, z_mm, float(yaw))
        poses = (
            (names[0], RigidTransform.from_translation([0, 0, above_mm[0]]) * T_world),
            (names[1], T_world),
            (names[2], RigidTransform.from_translation([0, 0, above_mm[1]]) * T_world),
        )
        T_base = T_base_world * poses[0][1]
        try:
            sol = solve(arm, T_base, near, refuse=along_the_move(refuse, near))
        except KinematicsError as exc:
            reasons[k] = type(exc)(f"{names[0]}: {exc}")
            continue
        motion = float(np.sum((sol.joints_rad - near) ** 2))
        starts.append(
            (motion, k, T_world, poses, Waypoint(names[0], T_base, sol.joints_rad, sol.branch))
        )
    # the least motion first; the first whose other two waypoints can be planned too is kept
    for _motion, k, T_world, poses, first in sorted(starts, key=lambda s: (s[0], s[1])):
        q, waypoints = first.joints_rad, [first]
        try:
            for name, T in poses[1:]:
                T_base = T_base_world * T
                sol = solve(arm, T_base, q, refuse=along_the_move(refuse, q))
                q = sol.joints_rad
                waypoints.append(Waypoint(name, T_base, q, sol.branch))
        except KinematicsError as exc:
            reasons[k] = type(exc)(f"{name}: {exc}")
            continue
        return T_world, tuple(waypoints)
    raise reasons[min(reasons)]


def plan_grasp(
    arm: Arm,
    T_base_world: RigidTransform,
    part_id: str,
    part_class: str,
    x_mm: float,
    y_mm: float,
    grasp_z_mm: float,
    yaw_rad: float | None,
    *,
    symmetry_deg: float | None = 360.0,
    near_rad: ArrayLike | None = None,
    approach_mm: float = APPROACH_MM,
    retreat_mm: float = RETREAT_MM,
    inside_verified: bool = True,
    refuse: Callable[[np.ndarray], str | None] | None = None,
) -> GraspPlan:
    """Plan approach, grasp and retreat for one part, or say why it cannot be picked.

    Parameters
    ----------
    arm : Arm
        The arm, its TCP the gripper's grasp point.
    T_base_world : RigidTransform
        World (CMM) mm -> base mm, from a verified robot-base file.
    x_mm, y_mm : float
        The part's footprint centre, world frame.
    grasp_z_mm : float
        The TCP's height at the grasp, world frame (the plane's z plus the catalogue's grip
        height, :func:`grip_height_mm`).
    yaw_rad : float or None
        The part's yaw (None: a circle).
    symmetry_deg : float or None
        The part's rotational symmetry (360: none; 60: a hexagon; None: any yaw).
    near_rad : array_like, shape (n,), optional
        The current joints (default 0).
    inside_verified : bool
        Whether the part lies inside the camera transform's verified region; a part outside it
        is not planned.
    refuse : callable, optional
        Solutions to refuse (:func:`above_the_plane`); see :func:`metro.robot.kinematics.solve`.
    """
    near = np.zeros(arm.n_joints) if near_rad is None else np.asarray(near_rad, dtype=float)
    yaws = _equivalent_yaws(yaw_rad, symmetry_deg)
    first = tool_down(x_mm, y_mm, grasp_z_mm, float(yaws[0]))
    if not inside_verified:
        return GraspPlan(
            part_id, part_class, first, False, "outside the verified region of the transform"
        )
    try:
        T_world, waypoints = plan_tool_down(
            arm, T_base_world, x_mm, y_mm, grasp_z_mm, yaws, near,
            ("approach", "grasp", "retreat"), (approach_mm, retreat_mm), refuse,
        )  # fmt: skip
    except KinematicsError as exc:
        return GraspPlan(part_id, part_class, first, False, str(exc))
    return GraspPlan(part_id, part_class, T_world, True, None, waypoints)


@dataclass(frozen=True, eq=False)
class PartPlan:
    """What the arm does with one part: grasp it, put it down where it goes; or why it does not.

    ``target`` is ``{"to": "bin", "bin": name}`` or ``{"to": "hole", "plate": id, "hole": k,
    "shape": ..., "clearance_mm": ...}`` (k from 1, the catalogue's order); ``note`` why a solid
    went to a bin and not a hole.
    """

    part_id: str
    part_class: str
    pickable: bool
    reason: str | None = None
    grasp: GraspPlan | None = None
    target: dict | None = None
    T_world_place: RigidTransform | None = None
    place_waypoints: tuple[Waypoint, ...] = ()
    note: str | None = None

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """Every waypoint in the order the arm goes through them."""
        return (*(self.grasp.waypoints if self.grasp else ()), *self.place_waypoints)

    def row_fields(self) -> dict:
        """The keys this plan adds to (or changes in) the part's picks.json row."""
        if not self.pickable:
            return {"pickable": False, "reason": self.reason}
        g = self.grasp.grasp
        yaw = self.grasp.T_world_grasp.rotation.as_euler("ZYX")[0]
        place_yaw = self.T_world_place.rotation.as_euler("ZYX")[0]
        return {
            "pickable": True,
            "reason": None,
            "base_mm": g.T_base_tcp.translation.tolist(),
            "joints_rad": np.asarray(g.joints_rad, dtype=float).tolist(),
            "grasp": {
                "world_mm": self.grasp.T_world_grasp.translation.tolist(),
                "yaw_deg": float(np.degrees(yaw)),
                "base_mm": g.T_base_tcp.translation.tolist(),
                "rotvec_rad": g.T_base_tcp.rotation.as_rotvec().tolist(),
                "branch": g.branch,
                "waypoints": [w.to_dict() for w in self.grasp.waypoints],
            },
            "place": {
                **self.target,
                "world_mm": self.T_world_place.translation.tolist(),
                "yaw_deg": float(np.degrees(place_yaw)),
                "note": self.note,
                "waypoints": [w.to_dict() for w in self.place_waypoints],
            },
        }


def plan_cell(
    rows: list[dict],
    catalogue: Catalogue,
    arm: Arm,
    T_base_world: RigidTransform,
    bins: Sequence[Bin],
    home_rad: ArrayLike | None = None,
    approach_mm: float = APPROACH_MM,
    retreat_mm: float = RETREAT_MM,
    plane_z_mm: float = 0.0,
) -> list[PartPlan]:
    """Plan every part of one image in order: grasp it, take it to its bin or hole.

    Parameters
    ----------
    rows : list of dict
        picks.json part rows of one image (``metro.workflows.pick.part_rows``), in pick order.
    catalogue : metro.robot.parts.Catalogue
    arm, T_base_world
        The arm (its TCP the gripper's) and the verified world -> base transform.
    bins : sequence of metro.robot.placements.Bin
    home_rad : array_like, optional
        The joints the arm starts from (default 0); each plan starts nearest the last one's end.
    plane_z_mm : float
        The work plane's height in the world frame (parts rest on it).

    Returns
    -------
    list of PartPlan
        One per row, in the rows' order. Parts not picked (unknown, outside the verified region,
        no place, unreachable, an assembly plate) keep ``pickable`` false with the reason.
    """
    from metro.robot.placements import HOLE_PERIOD_DEG, bin_for, fitting_hole, plate_holes

    q = np.zeros(arm.n_joints) if home_rad is None else np.asarray(home_rad, dtype=float)
    refuse = above_the_plane(arm, T_base_world, plane_z_mm)
    holes = plate_holes(rows, catalogue)
    taken: set = set()
    filled: dict[str, int] = {}  # parts planned into each bin so far: the next one's spot
    plans = []
    for row in rows:
        pid, cls = row["id"], row["class"]
        part = catalogue.by_name.get(cls)
        if part is None or not row["pickable"]:
            plans.append(PartPlan(pid, cls, False, row["reason"]))
            continue
        if part.kind == "plate":
            plans.append(
                PartPlan(
                    pid, cls, False, "an assembly plate: solids are placed into it, not picked"
                )
            )
            continue
        hole, note = (None, None)
        if part.kind == "solid":
            hole, note = fitting_hole(part, holes, taken)
        home_bin = None if hole is not None else bin_for(part, bins)
        if hole is None and home_bin is None:
            why = f"no bin takes a {cls!r}" + (f" ({note})" if note else "")
            plans.append(PartPlan(pid, cls, False, why))
            continue
        z = plane_z_mm + grip_height_mm(part)
        yaw = None if row["yaw_deg"] is None else np.radians(row["yaw_deg"])
        grasp = plan_grasp(
            arm, T_base_world, pid, cls, row["x_mm"], row["y_mm"], z, yaw,
            symmetry_deg=grip_symmetry_deg(part), near_rad=q,
            approach_mm=approach_mm, retreat_mm=retreat_mm, refuse=refuse,
        )  # fmt: skip
        if not grasp.pickable:
            plans.append(PartPlan(pid, cls, False, f"robot: {grasp.reason}", grasp))
            continue
        q_after = grasp.waypoints[-1].joints_rad
        if hole is not None:
            target = {
                "to": "hole",
                "plate": hole["plate"],
                "hole": hole["index"] + 1,  # as the catalogue lists them, from 1
                "shape": hole["shape"],
                "clearance_mm": hole["size_mm"] - part.size,
            }
            hole_yaw = hole["yaw_deg"]
            period = HOLE_PERIOD_DEG[hole["shape"]]
            yaws = _equivalent_yaws(None if hole_yaw is None else np.radians(hole_yaw), period)
            xyz = (hole["x_mm"], hole["y_mm"], z)  # a through hole: it rests on the plane
        else:
            xyz, spot, lap = home_bin.drop_mm(filled.get(home_bin.name, 0))
            n_spots = len(home_bin.spots_mm())
            target = {"to": "bin", "bin": home_bin.name, "spot": spot, "spots": n_spots}
            target["round"] = lap
            grasp_yaw = grasp.T_world_grasp.rotation.as_euler("ZYX")[0]
            yaws = _equivalent_yaws(grasp_yaw, None)  # a bin takes any yaw; the grasp's first
        try:
            T_place, place = plan_tool_down(
                arm, T_base_world, *xyz, yaws, q_after,
                ("place_approach", "place", "place_retreat"), (approach_mm, retreat_mm), refuse,
            )  # fmt: skip
        except KinematicsError as exc:
            where = "its bin" if hole is None else "its hole"
            plans.append(PartPlan(pid, cls, False, f"robot: {where}: {exc}", grasp, target))
            continue
        if hole is not None:
            taken.add((hole["plate"], hole["index"]))
        else:
            filled[home_bin.name] = filled.get(home_bin.name, 0) + 1
        plans.append(PartPlan(pid, cls, True, None, grasp, target, T_place, place, note))
        q = place[-1].joints_rad
    return plans
