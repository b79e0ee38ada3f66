"""MuJoCo, imported as the physics cell needs it: physics only (no OpenGL), and with a clear
message when the ``sim`` extra is not installed."""

from __future__ import annotations

import os
from types import ModuleType
from typing import TYPE_CHECKING

from metro.errors import MetroError

if TYPE_CHECKING:
    import mujoco


def import_mujoco() -> ModuleType:
    """The ``mujoco`` module, with its OpenGL context off unless the user asks for one.

    metro steps MuJoCo's physics and draws every image with its own renderer (MuJoCo's cameras
    are pinholes), so ``MUJOCO_GL`` defaults to ``disable``: ``import mujoco`` then loads no
    OpenGL library, and runs on a machine without EGL or a display. It must be set before the
    first ``import mujoco``; a value the user set (``egl`` to render, as the tests do) is kept.

    Raises
    ------
    MetroError
        MuJoCo is not installed (``pip install 'metro[sim]'``).
    """
    os.environ.setdefault("MUJOCO_GL", "disable")
    try:
        import mujoco
    except ImportError as exc:
        raise MetroError(
            f"the simulated cell needs MuJoCo ({exc}): pip install 'metro[sim]'"
        ) from None
    return mujoco


def compile_cell(xml: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """(model, data) of an MJCF text."""
    mujoco = import_mujoco()
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)
