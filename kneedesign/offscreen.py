"""MuJoCo's GL backend for offscreen pictures, chosen where rendering starts (never on import).

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported (``mujoco.rendering.classic.gl_context``).
Importing kneedesign leaves the variable alone; each renderer calls :func:`use_offscreen_gl` just before it
makes a GL context. A value the user set is kept; unset, EGL is chosen (CPU rendering through Mesa works),
and when ``mujoco`` was imported earlier (the simulation imports it) its backend choice is read again, so
the renderer gets EGL instead of a window-system backend that fails on a headless machine.
"""

from __future__ import annotations

import importlib
import os
import sys

#: the backend chosen when the user set none
DEFAULT_MUJOCO_GL = "egl"
_GL_CONTEXT = "mujoco.rendering.classic.gl_context"  # where MuJoCo (3.4 and later) reads MUJOCO_GL


def use_offscreen_gl() -> str:
    """Choose the GL backend for offscreen rendering; returns the ``MUJOCO_GL`` in force."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    os.environ["MUJOCO_GL"] = DEFAULT_MUJOCO_GL
    gl_context = sys.modules.get(_GL_CONTEXT)
    if gl_context is not None:  # mujoco was imported before: let it read the variable again
        importlib.reload(gl_context)
    return DEFAULT_MUJOCO_GL


__all__ = ["DEFAULT_MUJOCO_GL", "use_offscreen_gl"]
