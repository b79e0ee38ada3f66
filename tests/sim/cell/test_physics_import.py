"""metro imports MuJoCo for its physics only: no OpenGL library is loaded, so the physics cell
(and `make demo`'s closed loop) runs on a machine without EGL or a display."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = """
import os
from metro.sim.cell.physics import import_mujoco
import_mujoco()
maps = open("/proc/self/maps").read()
print(os.environ["MUJOCO_GL"], "libEGL" in maps)
"""


def _probe(mujoco_gl: str | None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    if mujoco_gl is not None:
        env["MUJOCO_GL"] = mujoco_gl
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    return out.stdout.split()


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs Linux's /proc")
def test_mujoco_is_imported_without_opengl(mujoco):
    assert _probe(None) == ["disable", "False"]
    # its twin: asked for EGL (as the tests' one rendering test is), the same import loads it
    assert _probe("egl") == ["egl", "True"]
