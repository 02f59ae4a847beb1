"""Which OpenGL platform MuJoCo's offscreen renderer uses: chosen before ``mujoco`` is imported, or it has none."""

from __future__ import annotations

import os


def choose_offscreen_gl() -> None:
    """``MUJOCO_GL=egl`` where there is no display (a headless machine); a user's own setting is kept."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")
