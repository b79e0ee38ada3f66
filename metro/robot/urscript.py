"""The pick plans as a URScript program a Universal Robots controller runs.

One function, ``metro_pick()``: it sets the TCP of the arm file (so the poses mean the same point),
then for each planned part comes to its approach point by ``movej`` (the joints metro's inverse
kinematics chose: the branch is fixed, no surprise configuration), goes down to the grasp by
``movel`` (a straight line; the pose ``p[x, y, z, rx, ry, rz]``: metres and the rotation vector,
in the base frame), closes the gripper, retreats by ``movel``, goes to its bin or hole the same
way, opens the gripper, and leaves; at the end back to the start joints. The gripper is two
named functions, ``metro_gripper_close()`` and ``metro_gripper_open()``, by default a tool
digital output; replace their bodies with the gripper's own commands (a URCap's).

Numbers are written with Python's ``repr``: the shortest text that reads back as the same float,
so the program's poses are the plan's to the last bit.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from metro.robot.kinematics import Arm
    from metro.robot.plans import PartPlan

__all__ = ["MOVES", "urscript_program"]

#: How each waypoint is reached: by joints (movej) or in a straight line to the pose (movel).
MOVES = {
    "approach": "movej",
    "grasp": "movel",
    "retreat": "movel",
    "place_approach": "movej",
    "place": "movel",
    "place_retreat": "movel",
}
#: Speeds: joint moves (rad/s, rad/s^2), linear moves (m/s, m/s^2): UR's defaults, slow lines.
JOINT_SPEED = (1.05, 1.4)
LINEAR_SPEED = (0.1, 0.5)


def _num(value: float) -> str:
    return repr(float(value) + 0.0)  # no -0.0


def _list(values) -> str:
    return ", ".join(_num(v) for v in values)


def _pose(T_base_tcp) -> str:
    """``p[x, y, z, rx, ry, rz]``: metres, and the rotation vector (rad)."""
    xyz_m = np.asarray(T_base_tcp.translation, dtype=float) / 1000.0
    return f"p[{_list([*xyz_m, *T_base_tcp.rotation.as_rotvec()])}]"


def _comment(text: str) -> str:
    """One comment line of untrusted text: printable ASCII only."""
    return re.sub(r"[^\x20-\x7e]", "?", str(text))


def urscript_program(
    plans: Sequence[PartPlan],
    arm: Arm,
    home_rad: ArrayLike,
    *,
    header: tuple[str, ...] = (),
    tool_output: int = 0,
) -> str:
    """The program for the planned parts of :func:`metro.robot.plans.plan_cell`.

    Parameters
    ----------
    plans : sequence of metro.robot.plans.PartPlan
        Those not pickable are skipped (named in a comment).
    arm : metro.robot.kinematics.Arm
        Its TCP (``T_flange_tcp``) is set first.
    home_rad : array_like, shape (n,)
        The joints the plans start from; the program goes there first and last.
    header : tuple of str
        Comment lines at the top (provenance).
    tool_output : int
        The tool digital output the default gripper functions switch.
    """
    jv, ja = JOINT_SPEED
    lv, la = LINEAR_SPEED
    home = f"movej([{_list(home_rad)}], a={ja}, v={jv})"
    lines = [f"# {_comment(h)}" for h in header]
    lines += [
        "def metro_pick():",
        "  def metro_gripper_close():",
        "    # replace with the gripper's own command (its URCap's), e.g. rq_close_and_wait()",
        f"    set_tool_digital_out({tool_output}, True)",
        "    sleep(0.5)",
        "  end",
        "  def metro_gripper_open():",
        "    # replace with the gripper's own command, e.g. rq_open_and_wait()",
        f"    set_tool_digital_out({tool_output}, False)",
        "    sleep(0.5)",
        "  end",
        f"  set_tcp({_pose(arm.T_flange_tcp)})",
        f"  {home}  # start",
    ]
    for plan in plans:
        if not plan.pickable:
            lines.append(f"  # {_comment(plan.part_id)} ({_comment(plan.part_class)}): not picked")
            continue
        target = plan.target
        where = (
            f"bin {target['bin']}, spot {target['spot']} of {target['spots']}"
            + (f" (round {target['round']})" if target["round"] > 1 else "")
            if target["to"] == "bin"
            else f"hole {target['hole']} ({target['shape']}) of {target['plate']}"
        )
        lines.append(
            f"  # {_comment(plan.part_id)} ({_comment(plan.part_class)}) -> {_comment(where)}"
        )
        for w in plan.waypoints:
            move = MOVES[w.name]
            if move == "movej":
                lines.append(f"  movej([{_list(w.joints_rad)}], a={ja}, v={jv})  # {w.name}")
            else:
                lines.append(f"  movel({_pose(w.T_base_tcp)}, a={la}, v={lv})  # {w.name}")
            if w.name == "grasp":
                lines.append("  metro_gripper_close()")
            elif w.name == "place":
                lines.append("  metro_gripper_open()")
    lines += [f"  {home}  # back to the start", "end", "metro_pick()", ""]
    return "\n".join(lines)
