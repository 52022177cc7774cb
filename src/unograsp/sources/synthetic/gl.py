"""Headless OpenGL for MuJoCo: choose EGL (or OSMesa) before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, at import time, so the choice has to be made
before the first ``import mujoco`` anywhere in the process. :func:`mujoco_module`
does that, and :func:`check_gl` turns a missing or broken GL into one clear
:class:`~unograsp.errors.UsageError` naming the Debian packages that fix it.
"""

from __future__ import annotations

import os
import sys
from types import ModuleType

from unograsp.errors import UsageError, require

GL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6"
_GL_HINT = (f"no working headless OpenGL for MuJoCo (tried {{tried}}: {{err}}); "
            f"install the Debian packages: apt-get install {GL_PACKAGES}")
_checked: dict[str, str] = {}


def mujoco_module() -> ModuleType:
    """Import MuJoCo with a headless GL backend chosen (EGL unless the user set one)."""
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "egl")
        if os.environ["MUJOCO_GL"] == "osmesa":
            # PyOpenGL needs the same choice, or it looks for GLX.
            os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        elif os.environ["MUJOCO_GL"] == "egl":
            os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return require("mujoco", "sim")


def _try_context(mujoco: ModuleType) -> None:
    ctx = mujoco.GLContext(16, 16)
    try:
        ctx.make_current()
    finally:
        ctx.free()


def check_gl() -> str:
    """Make sure a GL context can be created; return the backend name.

    EGL is tried first. When it fails and MuJoCo has not been imported yet,
    nothing can switch the backend in this process any more, so the error
    tells the user how to fall back (``MUJOCO_GL=osmesa``).

    Raises:
        UsageError: no working GL backend.
    """
    backend = os.environ.get("MUJOCO_GL", "egl")
    if backend in _checked:
        return backend
    mujoco = mujoco_module()
    backend = os.environ.get("MUJOCO_GL", "egl")
    try:
        _try_context(mujoco)
    except Exception as exc:  # noqa: BLE001 - any GL failure means the same to the user
        tried = f"MUJOCO_GL={backend}"
        hint = _GL_HINT.format(tried=tried, err=str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
        if backend == "egl":
            hint += " (or run with MUJOCO_GL=osmesa)"
        raise UsageError(hint) from None
    _checked[backend] = "ok"
    return backend


def gl_available() -> bool:
    """True when MuJoCo imports and a headless GL context works (for test skips)."""
    try:
        check_gl()
    except UsageError:
        return False
    return True
