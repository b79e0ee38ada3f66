"""The URScript program (issue 12, section 3): it parses as the program meant.

The program is read back by a small parser of its own statements (independent of the writer):
its moves come in the plan's order, each ``movej`` carries the plan's joints exactly, each
``movel`` pose is where those joints put the TCP (forward kinematics, metres and rotation
vector) to 1e-9, the gripper closes after each grasp and opens after each place. The twin: a
program planned with a wrong arm model (d4 1 mm long) fails the same check.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from metro.robot.placements import DEFAULT_BINS
from metro.robot.plans import plan_cell
from metro.robot.urscript import urscript_program
from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
from tests.robot.robot_cell import gripper_arm
from tests.robot.test_cell_plans import CAT, SCENE

TOL_M = 1e-9
STATEMENT = re.compile(
    r"^\s*(?:(movej)\(\[([^\]]*)\], a=[\d.]+, v=[\d.]+\)|(movel)\(p\[([^\]]*)\], a=[\d.]+, "
    r"v=[\d.]+\)|(metro_gripper_close|metro_gripper_open)\(\)|(set_tcp)\(p\[([^\]]*)\]\))"
)


def parse(program: str) -> list[tuple[str, np.ndarray | None]]:
    """The program's statements that move or grip, in order: (what, numbers)."""
    out = []
    for line in program.splitlines():
        m = STATEMENT.match(line.split("#")[0])
        if not m:
            continue
        what = next(g for g in (m.group(1), m.group(3), m.group(5), m.group(6)) if g)
        numbers = m.group(2) or m.group(4) or m.group(7)
        out.append((what, None if numbers is None else np.array(numbers.split(","), float)))
    return out


def check_program(program: str, plans, arm, home) -> float:
    """Compare the program with the plans; return the worst movel pose error against FK (m)."""
    steps = parse(program)
    assert steps[0][0] == "set_tcp"
    tcp = steps[0][1]
    np.testing.assert_allclose(tcp[:3] * 1000.0, arm.T_flange_tcp.translation, atol=1e-12)
    assert steps[1][0] == "movej" and np.array_equal(steps[1][1], home)
    assert steps[-1][0] == "movej" and np.array_equal(steps[-1][1], home)
    expected = []
    for plan in plans:
        if not plan.pickable:
            continue
        for w in plan.waypoints:
            expected.append(("movej" if w.name.endswith("approach") else "movel", w))
            if w.name == "grasp":
                expected.append(("metro_gripper_close", None))
            if w.name == "place":
                expected.append(("metro_gripper_open", None))
    body = steps[2:-1]
    assert [s[0] for s in body] == [e[0] for e in expected]
    worst = 0.0
    for (what, numbers), (_, w) in zip(body, expected, strict=True):
        if what == "movej":
            assert np.array_equal(numbers, w.joints_rad)  # the plan's joints, to the bit
        elif what == "movel":
            fk = arm.forward(w.joints_rad)
            err = np.linalg.norm(numbers[:3] - fk.translation / 1000.0)
            rot = Rotation.from_rotvec(numbers[3:]).as_matrix() - fk.rotation.as_matrix()
            worst = max(worst, err, np.abs(rot).max())
    return worst


@pytest.fixture(scope="module")
def planned():
    arm = gripper_arm()
    home = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    plans = plan_cell(SCENE, CAT, arm, DEFAULT_T_BASE_WORLD, DEFAULT_BINS, home)
    return arm, home, plans


def test_the_program_is_the_plan(planned):
    arm, home, plans = planned
    program = urscript_program(plans, arm, home, header=("a test",))
    assert sum(p.pickable for p in plans) == 7  # all but the plate and the unknown
    assert check_program(program, plans, arm, home) < TOL_M
    assert program.startswith("# a test\ndef metro_pick():\n")
    assert program.endswith("end\nmetro_pick()\n")
    # every def has its end: the two gripper functions and the program
    assert program.count("def ") == 3 and len(re.findall(r"^\s*end$", program, re.M)) == 3
    assert "# p2 (hole plate): not picked" in program
    assert "# p4 (blue triangular prism) -> hole 2 (triangle) of p2" in program
    assert "# p5 (yellow hexagonal prism) -> bin yellow solids, spot 1 of 5" in program
    assert "# p1 (M8 nut) -> bin nuts, spot 1 of 1" in program
    program.encode("ascii")


def test_twin_a_program_from_a_wrong_arm_model_is_not_where_the_arm_goes(planned):
    arm, home, _ = planned
    wrong = dataclasses.replace(arm, d_mm=arm.d_mm + np.array([0, 0, 0, 1.0, 0, 0]))
    plans = plan_cell(SCENE[:4], CAT, wrong, DEFAULT_T_BASE_WORLD, DEFAULT_BINS, home)
    program = urscript_program(plans, wrong, home)
    assert check_program(program, plans, arm, home) > 1e-4  # the real arm: 0.1 mm and more off


def test_untrusted_text_stays_in_its_comment(planned):
    arm, home, plans = planned
    bad = dataclasses.replace(plans[0], part_id="p1\nmovej([0,0,0,0,0,0])")
    program = urscript_program([bad], arm, home, header=("evil\r\nmovel(p[0,0,0,0,0,0])",))
    assert "\nmovej([0,0,0" not in program and "\nmovel(p[0,0,0" not in program
    assert len(parse(program)) == len(parse(urscript_program([plans[0]], arm, home)))
