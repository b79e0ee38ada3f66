"""Plans executed in physics: the arm's servos driven through each part's joint waypoints, the
part held by suction from the grasp to the place, and what really happened measured.

Per part (:class:`PartRun`): the TCP's position at the grasp (the arm settled on the grasp
waypoint's joints) against the true grip point (the part's physics pose, at the catalogue's grip
height: :func:`metro.robot.plans.grip_height_mm`), in mm, split into the plane (``xy``) and the
height (``z``); the TCP's yaw against the part's, modulo the grip's symmetry
(:func:`metro.robot.plans.grip_symmetry_deg`; None for a circle); and where the part came to
rest after it was let go: inside its bin's walls, or in its hole: the solid upright (within
:data:`UPRIGHT_DEG`) and its footprint at rest wholly inside the *true* hole (the physics plate's
pose and the catalogue's hole, not where the camera saw it), so both its place and its turn are
checked (a 25 mm cube in a 26 mm square hole fits turned by at most 2.3 deg), with the turn
against the hole's (``hole_yaw_error_deg``, modulo the hole's symmetry).

The servos follow each joint move as ``movej`` does (every joint along a straight line in joint
space, all arriving together, at most :data:`JOINT_SPEED_RAD_S`), then the arm settles until its
joints stop (:data:`SETTLE_RAD`, :data:`SETTLE_RAD_S`) or :data:`SETTLE_MAX_S` passes. The suction
is a weld constraint switched on at the grasp with the part's pose relative to the last link as it
then is (the part does not jump), and off at the place (the part drops into the bin).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import RigidTransform, Rotation

from metro.sim.cell.physics import compile_cell, import_mujoco
from metro.sim.cell.scene import MM, CellSpec, cell_mjcf

if TYPE_CHECKING:
    from metro.robot.parts import Catalogue
    from metro.robot.plans import PartPlan

__all__ = [
    "Frame",
    "JOINT_SPEED_RAD_S",
    "PartRun",
    "PhysicsCell",
    "execute_plans",
    "plan_waypoints",
]

#: The fastest joint's speed on a move (rad/s), and the shortest move (s).
JOINT_SPEED_RAD_S = 1.5
MIN_MOVE_S = 0.15
#: Settled: every joint within this of its target (rad) and slower than this (rad/s).
SETTLE_RAD = 1e-7
SETTLE_RAD_S = 1e-5
SETTLE_MAX_S = 1.0
#: After the last part: time for the dropped parts to come to rest (s).
REST_S = 0.5
#: A solid in a hole stands upright: its axis within this of the vertical (deg).
UPRIGHT_DEG = 1.0


def _wrap_deg(x: float, period: float) -> float:
    """``x`` reduced to (-period/2, period/2]."""
    return float(-((-x + period / 2) % period - period / 2))


@dataclass(frozen=True, eq=False)
class Frame:
    """The cell at one instant, for a recording: simulated time (s), the arm's chain (the base,
    each link's origin, the TCP; world mm, (n + 2, 3)), the parts' centres of mass (world mm),
    and which parts the suction holds."""

    time_s: float
    chain_mm: np.ndarray
    parts_mm: np.ndarray
    held: tuple[int, ...]


@dataclass(frozen=True)
class PartRun:
    """What the arm did with one part in physics (mm, deg)."""

    part_id: str
    part_class: str
    executed: bool
    reason: str | None = None
    grasp_error_mm: tuple[float, float, float] | None = None  # TCP minus true grip point, world
    yaw_error_deg: float | None = None  # TCP yaw minus the part's, modulo the grip's symmetry
    target: str | None = None  # "bin <name>" or "hole <k> of <plate>"
    final_mm: tuple[float, float, float] | None = None  # the part's centre of mass at rest
    in_target: bool | None = None
    final_yaw_deg: float | None = None  # the part's x axis at rest, from world +x toward +y
    hole_yaw_error_deg: float | None = None  # at rest, minus the true hole's, modulo its symmetry

    @property
    def grasp_xy_error_mm(self) -> float | None:
        e = self.grasp_error_mm
        return None if e is None else math.hypot(e[0], e[1])

    def to_dict(self) -> dict:
        e = self.grasp_error_mm
        return {
            "id": self.part_id,
            "class": self.part_class,
            "executed": self.executed,
            "reason": self.reason,
            "grasp_error_mm": None if e is None else list(e),
            "grasp_error_xy_mm": self.grasp_xy_error_mm,
            "grasp_error_norm_mm": None if e is None else float(np.linalg.norm(e)),
            "yaw_error_deg": self.yaw_error_deg,
            "target": self.target,
            "final_mm": None if self.final_mm is None else list(self.final_mm),
            "in_target": self.in_target,
            "final_yaw_deg": self.final_yaw_deg,
            "hole_yaw_error_deg": self.hole_yaw_error_deg,
        }


def plan_waypoints(plan: PartPlan | dict) -> list[tuple[str, np.ndarray]]:
    """(name, joints rad) of every waypoint of a plan, in order: a
    :class:`metro.robot.plans.PartPlan`, or a picks.json part row of ``metro pick --robot``."""
    if isinstance(plan, dict):
        if not plan.get("pickable") or "grasp" not in plan:
            return []
        rows = [*plan["grasp"]["waypoints"], *plan["place"]["waypoints"]]
        return [(w["name"], np.asarray(w["joints_rad"], dtype=float)) for w in rows]
    return [(w.name, np.asarray(w.joints_rad, dtype=float)) for w in plan.waypoints]


class PhysicsCell:
    """A compiled cell: the arm's servos, the suction, the TCP's and the parts' poses."""

    def __init__(
        self, spec: CellSpec, home_rad: ArrayLike | None = None, record_every_s: float | None = None
    ) -> None:
        """``record_every_s``: keep a :class:`Frame` of the cell every so often (simulated
        seconds) in :attr:`frames`, for a recording; None keeps none."""
        self.mujoco = import_mujoco()
        self.spec = spec
        self.model, self.data = compile_cell(cell_mjcf(spec))
        n = spec.arm.n_joints
        self.n = n
        home = np.zeros(n) if home_rad is None else np.asarray(home_rad, dtype=float)
        self.data.qpos[:n] = home
        self.data.ctrl[:n] = home
        self.mujoco.mj_forward(self.model, self.data)
        self._tcp = self.model.site("tcp").id
        self._last_link = self.model.body(f"link{n}").id
        self._grips = [self.model.equality(f"grip{k}").id for k in range(len(spec.parts))]
        self._bodies = [self.model.body(f"part{k}").id for k in range(len(spec.parts))]
        self._links = [self.model.body(f"link{i + 1}").id for i in range(n)]
        self.frames: list[Frame] = []
        dt = self.model.opt.timestep
        self._record_steps = None if record_every_s is None else max(1, round(record_every_s / dt))
        self._steps = 0
        self._observe()

    def _observe(self) -> None:
        if self._record_steps is None or self._steps % self._record_steps:
            return
        d = self.data
        base = self.spec.T_world_base.translation
        chain = np.vstack([base, d.xpos[self._links] / MM, d.site_xpos[self._tcp] / MM])
        self.frames.append(
            Frame(
                float(d.time),
                chain,
                np.array([d.xipos[b] / MM for b in self._bodies]).reshape(-1, 3),
                tuple(int(k) for k in np.flatnonzero(d.eq_active[self._grips]))
                if self._grips
                else (),
            )
        )

    def _step(self, n: int = 1) -> None:
        if self._record_steps is None:
            self.mujoco.mj_step(self.model, self.data, nstep=n)
            return
        for _ in range(n):
            self.mujoco.mj_step(self.model, self.data)
            self._steps += 1
            self._observe()

    @property
    def joints_rad(self) -> np.ndarray:
        return self.data.qpos[: self.n].copy()

    def step(self, seconds: float) -> None:
        self._step(max(1, int(round(seconds / self.model.opt.timestep))))

    def move_to(self, target_rad: ArrayLike) -> float:
        """A joint move to ``target_rad`` (rad), then settle; returns the largest joint error
        left (rad)."""
        target = np.asarray(target_rad, dtype=float)
        start = self.data.ctrl[: self.n].copy()
        duration = max(MIN_MOVE_S, float(np.max(np.abs(target - start))) / JOINT_SPEED_RAD_S)
        dt = self.model.opt.timestep
        steps = int(math.ceil(duration / dt))
        for k in range(1, steps + 1):
            self.data.ctrl[: self.n] = start + (target - start) * (k / steps)
            self._step()
        for _ in range(int(SETTLE_MAX_S / dt / 10)):
            err = np.max(np.abs(self.data.qpos[: self.n] - target))
            if err < SETTLE_RAD and np.max(np.abs(self.data.qvel[: self.n])) < SETTLE_RAD_S:
                break
            self._step(10)
        return float(np.max(np.abs(self.data.qpos[: self.n] - target)))

    def tcp_pose(self) -> RigidTransform:
        """``T_world_tcp`` (mm) as the physics has it now."""
        R = self.data.site_xmat[self._tcp].reshape(3, 3)
        return RigidTransform.from_components(
            self.data.site_xpos[self._tcp] / MM, Rotation.from_matrix(R)
        )

    def part_pose(self, k: int) -> RigidTransform:
        """``T_world_part`` (mm) of part ``k`` now."""
        b = self._bodies[k]
        q = self.data.xquat[b]
        return RigidTransform.from_components(
            self.data.xpos[b] / MM, Rotation.from_quat(q, scalar_first=True)
        )

    def part_centre_mm(self, k: int) -> np.ndarray:
        return self.data.xipos[self._bodies[k]] / MM

    def grip(self, k: int) -> None:
        """Suction on: part ``k`` held where it is relative to the last link."""
        m, d = self.model, self.data
        b1, b2 = self._last_link, self._bodies[k]
        X1 = RigidTransform.from_components(
            d.xpos[b1], Rotation.from_quat(d.xquat[b1], scalar_first=True)
        )
        X2 = RigidTransform.from_components(
            d.xpos[b2], Rotation.from_quat(d.xquat[b2], scalar_first=True)
        )
        rel = X1.inv() * X2
        e = self._grips[k]
        m.eq_data[e, 0:3] = 0.0  # anchor: body2's origin
        m.eq_data[e, 3:6] = rel.translation
        m.eq_data[e, 6:10] = rel.rotation.as_quat(scalar_first=True)
        m.eq_data[e, 10] = 1.0  # torquescale
        d.eq_active[e] = 1

    def release(self, k: int) -> None:
        self.data.eq_active[self._grips[k]] = 0


def _target_name(plan) -> str | None:
    target = plan.get("place") if isinstance(plan, dict) else plan.target
    if not target:
        return None
    if target["to"] == "bin":
        return f"bin {target['bin']}"
    return f"hole {target['hole']} of {target['plate']}"


def _in_target(
    cell: PhysicsCell, plan, k: int, bins, part_index: dict
) -> tuple[bool | None, float | None]:
    """(whether part ``k`` rests in its target, its yaw minus its hole's; see the module)."""
    target = plan.get("place") if isinstance(plan, dict) else plan.target
    centre = cell.part_centre_mm(k)
    if target["to"] == "bin":
        b = next((b for b in bins if b.name == target["bin"]), None)
        if b is None:
            return None, None
        inside = np.all(np.abs(centre[:2] - np.asarray(b.xyz_mm[:2])) <= np.asarray(b.inner_mm) / 2)
        return bool(inside), None
    plate_k = part_index.get(target["plate"])
    if plate_k is None:  # the plate the plan saw is no physics part: nothing to be in
        return None, None
    return _in_hole(cell, k, plate_k, target["hole"] - 1)


def _in_hole(cell: PhysicsCell, k: int, plate_k: int, hole_idx: int) -> tuple[bool, float | None]:
    """Part ``k`` (a solid) upright, its footprint inside hole ``hole_idx`` of the plate part
    ``plate_k`` (the plate's frame: its pose in physics, its catalogue geometry)."""
    from metro.sim.parts_scene import SYMMETRY_DEG, _hole_shape, _part_pieces, _Sphere

    plate = cell.spec.parts[plate_k].part
    hole = plate.holes[hole_idx]
    shape = _hole_shape(hole.shape, hole.size, plate.hole_centres()[hole_idx])
    T_plate_world = cell.part_pose(plate_k).inv()
    T_world_part = cell.part_pose(k)
    (piece,), _material = _part_pieces(cell.spec.parts[k].part)
    if isinstance(piece, _Sphere):  # it may roll: its footprint is under its centre
        upright = True
        centre = T_plate_world.apply(cell.part_centre_mm(k))[:2]
        points, radius = centre[None], piece.radius
    else:
        axis = T_world_part.rotation.apply([0.0, 0.0, 1.0])
        upright = math.degrees(math.acos(min(1.0, axis[2]))) <= UPRIGHT_DEG
        corners = np.column_stack([piece.shape.corners, np.zeros(len(piece.shape.corners))])
        points, radius = (T_plate_world * T_world_part).apply(corners)[:, :2], 0.0
    if shape.corners is None:  # a circular hole
        inside = np.all(np.hypot(*(points - shape.centre).T) + radius <= shape.radius)
    else:
        inside = np.all(points @ shape.normals.T + radius <= shape.offsets)
    yaw_error = None
    if hole.shape != "circle" and not isinstance(piece, _Sphere):
        x = (T_plate_world * T_world_part).rotation.apply([1.0, 0.0, 0.0])
        # the hole's yaw in the plate's frame: a triangle's vertex along +x, a square's side
        yaw_error = _wrap_deg(math.degrees(math.atan2(x[1], x[0])), SYMMETRY_DEG[hole.shape])
    return bool(upright and inside), yaw_error


def execute_plans(
    cell: PhysicsCell, plans: Sequence[PartPlan | dict], part_index: dict, catalogue: Catalogue
) -> list[PartRun]:
    """Execute each plan in order, measuring as the module says.

    Parameters
    ----------
    cell : PhysicsCell
    plans : sequence
        :class:`metro.robot.plans.PartPlan` or picks.json part rows, in pick order.
    part_index : dict
        Plan's part id -> the index of the physics part it is (the truth behind the vision).
    catalogue : metro.robot.parts.Catalogue
    """
    from metro.robot.plans import grip_height_mm, grip_symmetry_deg

    runs, held = [], []
    for plan in plans:
        pid = plan["id"] if isinstance(plan, dict) else plan.part_id
        cls = plan["class"] if isinstance(plan, dict) else plan.part_class
        waypoints = plan_waypoints(plan)
        if not waypoints:
            reason = plan.get("reason") if isinstance(plan, dict) else plan.reason
            runs.append(PartRun(pid, cls, False, reason or "no plan"))
            continue
        k = part_index.get(pid)
        if k is None:
            runs.append(PartRun(pid, cls, False, "no simulated part under this pick"))
            continue
        true_part = cell.spec.parts[k].part
        error = yaw_error = None
        for name, q in waypoints:
            cell.move_to(q)
            if name == "grasp":
                T_part = cell.part_pose(k)
                T_tcp = cell.tcp_pose()
                grip_point = T_part.apply([0.0, 0.0, grip_height_mm(true_part)])
                error = tuple(float(v) for v in T_tcp.translation - grip_point)
                symmetry = grip_symmetry_deg(true_part)
                if symmetry is not None:
                    x_tcp = T_tcp.rotation.apply([1.0, 0.0, 0.0])
                    x_part = T_part.rotation.apply([1.0, 0.0, 0.0])
                    yaw = math.degrees(
                        math.atan2(x_tcp[1], x_tcp[0]) - math.atan2(x_part[1], x_part[0])
                    )
                    yaw_error = _wrap_deg(yaw, symmetry)
                cell.grip(k)
            elif name == "place":
                cell.release(k)
        held.append((len(runs), plan, k))
        runs.append(PartRun(pid, cls, True, None, error, yaw_error, _target_name(plan)))
    cell.step(REST_S)
    for i, plan, k in held:
        r = runs[i]
        final = tuple(float(v) for v in cell.part_centre_mm(k))
        x = cell.part_pose(k).rotation.apply([1.0, 0.0, 0.0])
        in_target, hole_yaw = _in_target(cell, plan, k, cell.spec.bins, part_index)
        runs[i] = PartRun(
            r.part_id, r.part_class, True, None, r.grasp_error_mm, r.yaw_error_deg, r.target,
            final, in_target, math.degrees(math.atan2(x[1], x[0])), hole_yaw,
        )  # fmt: skip
    return runs
