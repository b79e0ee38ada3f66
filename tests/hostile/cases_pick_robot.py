"""``metro pick --robot --arm --bins --urscript`` (issue 12, section 3): bad robot inputs refused.

The valid run is ``cases_pick``'s (the hostile cell's affine transform, a blank plate) with a
robot-base file (``tests.robot.robot_cell``: touches of the demo artefact, calibrated) and the
UR5e with a gripper; each row breaks one thing. A file metro would sign (a failed verdict, the
frames swapped, a robot 3 m away) is re-signed the way metro signs, so that the check under test
is the one that refuses it, not the hash.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from tests.hostile.cases_pick import _plate, _transform
from tests.hostile.catalogue import Case, combine, existing, text


@functools.cache
def _base_text() -> str:
    import tempfile

    from tests.robot.robot_cell import robot_base_file

    with tempfile.TemporaryDirectory() as folder:
        return robot_base_file(Path(folder)).read_text()


def _sign(doc: dict) -> str:
    from metro.robot.transform import canonical_json, content_sha256

    doc = json.loads(canonical_json({k: v for k, v in doc.items() if k != "sha256"}))
    doc["sha256"] = content_sha256(doc)
    return json.dumps(doc)


def base(change=None, key: str = "base", signed: bool = True):
    """The valid robot-base file, or ``change(doc)`` applied (re-signed unless ``signed=False``)."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        path = tmp / ("base.json" if key == "base" else f"{key}.base.json")
        if change is None:
            path.write_text(_base_text())
        else:
            doc = json.loads(_base_text())
            change(doc)
            path.write_text(_sign(doc) if signed else json.dumps(doc))
        return {key: path}

    return build


def _arm(tmp: Path, valid) -> dict[str, Path]:
    from tests.robot.robot_cell import gripper_arm_file

    return {"arm": gripper_arm_file(tmp)}


def _nut_scene(tmp: Path, valid) -> dict[str, Path]:
    """An M8 nut on the hostile cell's plate (the camera the valid transform was made for)."""
    import cv2
    import numpy as np

    from metro.robot.parts import default_parts
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from tests.robot.vision.scene import render

    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(7))  # the fixture's cell
    path = tmp / "nut.png"
    cv2.imwrite(str(path), render(cell.camera, [(default_parts().by_name["M8 nut"], (150, 90), 0)]))
    return {"scene": path}


def _swap_frames(doc):
    doc["T_base_world"]["from"], doc["T_base_world"]["to"] = "base", "world"


def _far(doc):
    from scipy.spatial.transform import RigidTransform

    from metro.frames import transform_from_dict, transform_to_dict

    T = RigidTransform.from_translation([3000.0, 0, 0]) * transform_from_dict(doc["T_base_world"])
    doc["T_base_world"] = transform_to_dict(T, "base", "world")


VALID = combine(_transform, _plate, base(), _arm)
RUN = "pick {plate} --transform {transform} --robot {base} --arm {arm} -o {tmp}/picks.json"
BAD_BASE = RUN.replace("{base}", "{bad}")

CASES = [
    Case(
        "pick-robot-base-tampered",
        BAD_BASE,
        combine(VALID, base(lambda d: d.update(tolerance_mm=5.0), key="bad", signed=False)),
        stderr=r"sha256 mismatch",
    ),
    Case(
        "pick-robot-base-failed",
        BAD_BASE,
        combine(VALID, base(lambda d: d.update(verdict="fail"), key="bad")),
        stderr=r"verdict is 'fail', not 'pass'",
    ),
    Case(
        "pick-robot-base-frames-swapped",
        BAD_BASE,
        combine(VALID, base(_swap_frames, key="bad")),
        stderr=r"maps base -> world, not world -> base",
    ),
    Case(
        "pick-robot-base-is-a-camera-transform",
        RUN.replace("{base}", "{transform}"),
        VALID,
        stderr=r"not a metro.robot_base file",
        blame="transform",
    ),
    Case(
        "pick-robot-base-missing",
        RUN.replace("{base}", "{tmp}/nope.json"),
        combine(VALID, lambda tmp, valid: {"bad": tmp / "nope.json"}),
        stderr=r"nope.json",
    ),
    Case(
        "pick-robot-arm-unknown",
        RUN.replace("{arm}", "ur6"),
        VALID,
        stderr=r"unknown arm 'ur6': give an arm file \(.toml\) or one of",
        blame="",
    ),
    Case(
        "pick-robot-arm-missing",
        RUN.replace("{arm}", "{tmp}/nope.toml"),
        combine(VALID, lambda tmp, valid: {"bad": tmp / "nope.toml"}),
        stderr=r"file not found",
    ),
    Case(
        "pick-robot-arm-bad-file",
        RUN.replace("{arm}", "{bad}"),
        combine(VALID, text("arm.toml", '[arm]\nname = "x"\nspeed = 3\n')),
        stderr=r"unknown key",
    ),
    Case(
        "pick-robot-arm-of-another-robot",
        RUN.replace("{arm}", "abb_irb120"),
        VALID,
        stderr=r"calibrated with the arm 'UR5e', but the arm given is 'IRB 120'",
        blame="base",
    ),
    Case(
        "pick-robot-without-arm",
        "pick {plate} --transform {transform} --robot {base} -o {tmp}/picks.json",
        VALID,
        stderr=r"--robot needs the arm",
        blame="",
    ),
    Case(
        "pick-urscript-without-robot",
        "pick {plate} --transform {transform} --urscript {tmp}/p.script -o {tmp}/picks.json",
        VALID,
        stderr=r"give --robot too",
        blame="",
    ),
    Case(
        "pick-home-deg-without-robot",
        "pick {plate} --transform {transform} --home-deg 0,0,0,0,0,0 -o {tmp}/picks.json",
        VALID,
        stderr=r"give --robot too",
        blame="",
    ),
    Case(
        "pick-urscript-exists",
        RUN + " --urscript {existing}",
        combine(VALID, existing("pick.script")),
        stderr=r"exists",
        blame="existing",
    ),
    Case(
        "pick-arm-without-robot",
        "pick {plate} --transform {transform} --arm {arm} -o {tmp}/picks.json",
        VALID,
        stderr=r"--arm, --bins, --home-deg and --urscript plan for a robot: give --robot too",
        blame="",
    ),
    Case(
        "pick-bins-unknown-class",
        RUN + " --bins {bad}",
        combine(
            VALID,
            text("bins.toml", '[[bin]]\nname = "a"\nxyz_mm = [0, 0, 40]\nclasses = ["M9 nut"]\n'),
        ),
        stderr=r"line 4: bin 'a': no part 'M9 nut' in the parts catalogue",
    ),
    Case(
        "pick-bins-inner-not-positive",
        RUN + " --bins {bad}",
        combine(
            VALID,
            text(
                "bins.toml",
                '[[bin]]\nname = "a"\nxyz_mm = [0, 0, 40]\nkinds = ["nut"]\ninner_mm = [44, 0]\n',
            ),
        ),
        stderr=r"line 5: bin 'a': inner_mm must be \[x, y\], two positive numbers in mm",
    ),
    Case(
        "pick-bins-spot-wider-than-the-bin",
        RUN + " --bins {bad}",
        combine(
            VALID,
            text(
                "bins.toml",
                '[[bin]]\nname = "a"\nxyz_mm = [0, 0, 40]\nkinds = ["nut"]\n'
                "inner_mm = [44, 200]\nspot_mm = 45\n",
            ),
        ),
        stderr=r"line 6: bin 'a': spot_mm must be .* at most the bin's inner sides \(44 x 200 mm\)",
    ),
    Case(
        "pick-bins-not-toml",
        RUN + " --bins {bad}",
        combine(VALID, text("bins.toml", "[[bin]\n")),
        stderr=r"not valid TOML",
    ),
    Case(
        "pick-bins-missing",
        RUN + " --bins {tmp}/nope.toml",
        combine(VALID, lambda tmp, valid: {"bad": tmp / "nope.toml"}),
        stderr=r"file not found",
    ),
    Case(
        "pick-home-deg-count",
        RUN + " --home-deg 0,0,0",
        VALID,
        stderr=r"--home-deg needs 6 finite joint values for UR5e",
        blame="",
    ),
    Case(
        "pick-home-deg-not-numbers",
        RUN + " --home-deg zero",
        VALID,
        exit=2,
        stderr=r"expected finite numbers",
        blame="",
    ),
    Case(
        "pick-robot-reaches-nothing",
        "pick {scene} --transform {transform} --robot {far} --arm {arm} -o {tmp}/picks.json",
        combine(VALID, _nut_scene, base(_far, key="far")),
        stderr=r"the arm UR5e can pick none of the 1 part\(s\) planned .*cannot reach",
        blame="far",
        marks=(pytest.mark.slow,),  # a rendered scene, picked: over a second
    ),
]
