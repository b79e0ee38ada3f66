"""The MJCF of a simulated cell, written from metro's own descriptions (nothing fetched).

Frames and units: MuJoCo's world frame *is* metro's world (CMM) frame, in metres (metro's mm
divided by 1000 on the way out, multiplied on the way back). The arm's base body sits at
``T_world_base``; each DH link is a body whose frame is the link's DH frame before its joint turns:
body ``link_i`` is placed in ``link_{i-1}`` at ``Tz(d) Tx(a) Rx(alpha)`` of row ``i-1`` (the base
at ``T_base_link0``) times ``Rz(theta_offset_i)``, and turns about its own z by the joint value,
so the chain is exactly :meth:`metro.robot.kinematics.Arm.forward`. The site ``tcp`` is the arm's
TCP (``T_flange_tcp`` after the last row). Links are capsules along each row's ``d`` then ``a``,
visual only (``contype = conaffinity = 0``: the plans keep the links clear of the table, and the
physics of the grasp is the suction's, not a collision's); ``gravcomp = 1`` compensates gravity
as a real controller does, and each joint has a position servo (``kp``, ``kv``).

The gripper is a suction cup at the TCP: a weld constraint per part (``grip_<k>``, inactive),
switched on at the grasp with the part's pose relative to the last link as it then is, off at the
place. Parts are free bodies, each the convex hull of the pieces metro's renderer draws
(:func:`metro.sim.parts_scene._part_pieces`; holes are visual only in MuJoCo: collision uses the
hull), a sphere a sphere; an assembly plate is visual only (a hull would fill its holes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from metro.robot.kinematics import Arm

if TYPE_CHECKING:
    from metro.robot.placements import Bin

__all__ = ["CellPart", "CellSpec", "cell_mjcf", "dh_row_transform"]

MM = 1e-3  # metro mm -> MuJoCo m

#: Link capsules' radius (m): about a UR5e's.
LINK_RADIUS_M = 0.04
#: The position servos: stiffness (N m / rad), damping (N m s / rad), the joints' armature.
SERVO_KP = 5000.0
SERVO_KV = 400.0
ARMATURE = 0.2
#: Physics time step (s).
TIMESTEP_S = 0.001
#: Contacts: MuJoCo's default (a 20 ms time constant, no no-slip pass) lets a part sink 0.08 mm
#: into the plate and a bolt on its tilted rest creep 0.26 mm/s; 4 ms and 5 no-slip iterations
#: hold every catalogue part within 0.003 mm of where it was put (measured over 4 s).
CONTACT_TIMECONST_S = 0.004
NOSLIP_ITERATIONS = 5
#: Bins (their inner sides are the ``Bin``'s): wall height and thickness (mm). A bin that takes
#: only solids has higher walls: when its bin was one spot wide they were dropped onto each other
#: (25 mm tall), and a sphere that landed on a prism (its centre 37.5 mm up) or on two (62.5 mm)
#: rolled off over a 12 mm wall and off the table (``metro simulate``, seeds 1 and 5).
BIN_WALL_MM = 12.0
BIN_WALL_SOLIDS_MM = 80.0
BIN_WALL_THICKNESS_MM = 2.0
#: The table's top is this far below the back-lit plate's (m): the plate's top is the plane z = 0.
TABLE_BELOW_M = 1e-4


def _f(values) -> str:
    """Floats at full precision (``repr`` round-trips), space separated."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose(T: RigidTransform) -> str:
    """``pos`` (m) and ``quat`` (w x y z) attributes of ``T`` (mm)."""
    q = T.rotation.as_quat(scalar_first=True)
    return f'pos="{_f(T.translation * MM)}" quat="{_f(q)}"'


def dh_row_transform(d_mm: float, a_mm: float, alpha_rad: float) -> RigidTransform:
    """The fixed part of a standard DH row, ``Tz(d) Tx(a) Rx(alpha)`` (mm)."""
    return RigidTransform.from_components([a_mm, 0.0, d_mm], Rotation.from_euler("x", alpha_rad))


@dataclass(frozen=True, eq=False)
class CellPart:
    """A catalogue part at its true pose ``T_world_part`` (origin on the plane, z up, mm)."""

    part: object  # metro.robot.parts part
    T_world_part: RigidTransform
    colour_rgb: tuple[float, float, float] = (0.6, 0.6, 0.62)


@dataclass(frozen=True, eq=False)
class CellSpec:
    """Everything the MJCF of a cell is written from.

    ``T_world_base``: the arm's base in the world (mm); ``plane_size_mm``: the back-lit plate
    (its corner at the world origin, its top the plane z = 0); ``bins``:
    ``metro.robot.placements.Bin`` (the place point's x, y; the bin stands on the plane);
    ``camera``: a ``SimCamera`` (a pinhole from its K: vertical field of view and resolution) or
    None.
    """

    arm: Arm
    T_world_base: RigidTransform
    parts: tuple[CellPart, ...] = ()
    bins: tuple = ()
    plane_size_mm: tuple[float, float] = (350.0, 225.0)
    camera: object = None


def _arm_xml(arm: Arm, T_world_base: RigidTransform) -> str:
    lines = [f'<body name="base" {_pose(T_world_base)}>']
    lines.append(
        f'<geom type="cylinder" size="{_f([0.06, 0.02])}" pos="0 0 0.02" '
        'contype="0" conaffinity="0" rgba="0.3 0.3 0.35 1"/>'
    )
    fixed = arm.T_base_link0
    n = arm.n_joints
    for i in range(n):
        body = fixed * RigidTransform.from_rotation(
            Rotation.from_euler("z", arm.theta_offset_rad[i])
        )
        lo, hi = arm.lower_rad[i], arm.upper_rad[i]
        d, a = arm.d_mm[i] * MM, arm.a_mm[i] * MM
        lines.append(f'<body name="link{i + 1}" {_pose(body)} gravcomp="1">')
        lines.append(
            f'<joint name="j{i + 1}" type="hinge" axis="0 0 1" range="{_f([lo, hi])}" '
            f'limited="true" armature="{ARMATURE!r}" damping="0"/>'
        )
        for p0, p1 in (((0, 0, 0), (0, 0, d)), ((0, 0, d), (a, 0, d))):
            if math.dist(p0, p1) > 1e-6:
                lines.append(
                    f'<geom type="capsule" fromto="{_f([*p0, *p1])}" '
                    f'size="{LINK_RADIUS_M!r}" contype="0" conaffinity="0" '
                    'rgba="0.55 0.6 0.7 1" density="1000"/>'
                )
        if abs(d) + abs(a) <= 1e-6:  # a wrist row with no length still needs a mass
            lines.append(
                f'<geom type="sphere" size="{LINK_RADIUS_M!r}" contype="0" conaffinity="0" '
                'rgba="0.55 0.6 0.7 1"/>'
            )
        fixed = dh_row_transform(arm.d_mm[i], arm.a_mm[i], arm.alpha_rad[i])
    # the flange and the TCP in the last link's body
    lines.append(f'<site name="flange" {_pose(fixed)} size="0.005"/>')
    tcp = fixed * arm.T_flange_tcp
    lines.append(f'<site name="tcp" {_pose(tcp)} size="0.004" rgba="1 0 0 1"/>')
    # the suction gripper: a tube from the flange to the TCP and a cup at the TCP (visual)
    tool = arm.T_flange_tcp.translation * MM
    flange_origin = fixed.translation * MM
    tip = tcp.translation * MM
    if np.linalg.norm(tool) > 1e-6:
        lines.append(
            f'<geom type="capsule" fromto="{_f([*flange_origin, *tip])}" size="0.012" '
            'contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>'
        )
    lines.append("</body>" * n)
    lines.append("</body>")
    return "\n".join(lines)


def _rgba(rgb, alpha=1.0) -> str:
    return _f([*rgb, alpha])


def _part_xml(k: int, cp: CellPart) -> tuple[str, str]:
    """(assets, body) of part ``k``."""
    from metro.sim.parts_scene import _part_pieces, _Sphere

    pieces, _material = _part_pieces(cp.part)
    visual_only = cp.part.kind == "plate"
    assets, geoms = [], []
    contact = 'contype="0" conaffinity="0"' if visual_only else 'condim="4" friction="1 0.02 0.001"'
    for j, piece in enumerate(pieces):
        if isinstance(piece, _Sphere):
            geoms.append(
                f'<geom type="sphere" pos="{_f(piece.centre * MM)}" size="{piece.radius * MM!r}" '
                f'{contact} rgba="{_rgba(cp.colour_rgb)}" density="2000"/>'
            )
            continue
        name = f"part{k}_mesh{j}"
        assets.append(f'<mesh name="{name}" vertex="{_f(piece.vertices * MM)}"/>')
        geoms.append(
            f'<geom type="mesh" mesh="{name}" {contact} rgba="{_rgba(cp.colour_rgb)}" '
            'density="7800"/>'
        )
    body = [f'<body name="part{k}" {_pose(cp.T_world_part)}>']
    if not visual_only:  # a visual-only plate stays where it lies (free, it would fall through)
        body.append(f'<freejoint name="part{k}_free"/>')
    body.extend(geoms)
    body.append("</body>")
    return "\n".join(assets), "\n".join(body)


def bin_wall_mm(b: Bin) -> float:
    """The wall height of bin ``b`` (a :class:`metro.robot.placements.Bin`), mm."""
    return BIN_WALL_SOLIDS_MM if tuple(b.kinds) == ("solid",) else BIN_WALL_MM


def _bin_xml(k: int, b) -> str:
    x, y = b.xyz_mm[0] * MM, b.xyz_mm[1] * MM
    hx, hy = (side / 2 * MM for side in b.inner_mm)
    t = BIN_WALL_THICKNESS_MM / 2 * MM
    h = bin_wall_mm(b) / 2 * MM
    walls = [
        ((hx + t, 0.0), (t, hy + 2 * t)),
        ((-hx - t, 0.0), (t, hy + 2 * t)),
        ((0.0, hy + t), (hx, t)),
        ((0.0, -hy - t), (hx, t)),
    ]
    out = [f'<body name="bin{k}" pos="{_f([x, y, 0.0])}">']
    for (dx, dy), (sx, sy) in walls:
        out.append(
            f'<geom type="box" pos="{_f([dx, dy, h])}" size="{_f([sx, sy, h])}" '
            'rgba="0.35 0.3 0.25 1"/>'
        )
    out.append("</body>")
    return "\n".join(out)


def _camera_xml(camera) -> str:
    """A fixed pinhole camera with the camera's K (focal lengths and principal point, px) and
    resolution: the camera without its lens distortion (MuJoCo's cameras have none).

    MuJoCo's camera looks along its -z with y up; OpenCV's along +z with y down: the two differ by
    a half turn about x. With ``sensorsize`` in pixels MuJoCo takes ``focalpixel`` and
    ``principalpixel``; the latter is the image centre minus the principal point (measured:
    rendered spheres fall within 0.05 px of ``SimCamera.project(..., distort=False)``; with the
    opposite sign they are 6 and 5 px off).
    """
    w, h = camera.image_size
    K = np.asarray(camera.camera_matrix, dtype=float)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    principal = ((w - 1) / 2 - cx, (h - 1) / 2 - cy)  # metro: pixel (0, 0) is the first's centre
    T = camera.T_world_camera * RigidTransform.from_rotation(Rotation.from_euler("x", math.pi))
    return (
        f'<camera name="{camera.name}" mode="fixed" {_pose(T)} resolution="{int(w)} {int(h)}" '
        f'sensorsize="{int(w)} {int(h)}" focalpixel="{_f([fx, fy])}" '
        f'principalpixel="{_f(principal)}"/>'
    )


def cell_mjcf(spec: CellSpec) -> str:
    """The MJCF (XML text) of the cell ``spec`` describes."""
    w, h = spec.plane_size_mm[0] * MM, spec.plane_size_mm[1] * MM
    assets, bodies, welds = [], [], []
    for k, cp in enumerate(spec.parts):
        a, b = _part_xml(k, cp)
        assets.append(a)
        bodies.append(b)
        welds.append(f'<weld name="grip{k}" body1="link{spec.arm.n_joints}" body2="part{k}" '
                     'active="false" solref="0.005 1"/>')  # fmt: skip
    width, height = (1920, 1080) if spec.camera is None else spec.camera.image_size
    actuators = "\n".join(
        f'<position name="servo{i + 1}" joint="j{i + 1}" kp="{SERVO_KP!r}" kv="{SERVO_KV!r}"/>'
        for i in range(spec.arm.n_joints)
    )
    table = 0.01  # the table's half thickness (m), its top under the plate
    return f"""<mujoco model="metro cell">
<compiler angle="radian" autolimits="true"/>
<option timestep="{TIMESTEP_S!r}" integrator="implicitfast" gravity="0 0 -9.81"
        noslip_iterations="{NOSLIP_ITERATIONS}"/>
<default><geom solref="{_f([CONTACT_TIMECONST_S, 1.0])}"/></default>
<visual><global offwidth="{int(width)}" offheight="{int(height)}"/></visual>
<asset>
<material name="backlight" emission="1" rgba="1 1 1 1"/>
{chr(10).join(assets)}
</asset>
<worldbody>
<light name="top" pos="0 0 2" dir="0 0 -1" directional="true"/>
<geom name="table" type="box" pos="{_f([w / 2, h / 2, -TABLE_BELOW_M - table])}"
      size="{_f([w / 2 + 0.6, h / 2 + 0.6, table])}" rgba="0.15 0.15 0.16 1"/>
<geom name="backlit_plate" type="box" pos="{_f([w / 2, h / 2, -0.001])}"
      size="{_f([w / 2, h / 2, 0.001])}" material="backlight"/>
{"" if spec.camera is None else _camera_xml(spec.camera)}
{_arm_xml(spec.arm, spec.T_world_base)}
{chr(10).join(_bin_xml(k, b) for k, b in enumerate(spec.bins))}
{chr(10).join(bodies)}
</worldbody>
<equality>
{chr(10).join(welds)}
</equality>
<actuator>
{actuators}
</actuator>
</mujoco>
"""
