"""Headless OpenGL for MuJoCo: choose EGL (or OSMesa) before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, at import time, so the choice has to be made
before the first ``import mujoco`` anywhere in the process. :func:`mujoco_module`
does that, and :func:`check_gl` turns a missing or broken GL into one clear
:class:`~unograsp.errors.UsageError` naming the Debian packages that fix it.
"""

from __future__ import annotations

import os
import sys
import warnings
from types import ModuleType

import numpy as np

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
    """Create a context and a MuJoCo render context on it, then free both.

    A bare ``GLContext`` can "succeed" on a backend that cannot draw (GLX
    without a display), so the probe also makes an ``MjrContext`` for a
    one-geom model and reads one pixel back, which is what rendering does.
    """
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="16" offheight="16"/></visual>'
        '<worldbody><geom size="0.1"/></worldbody></mujoco>')
    ctx = mujoco.GLContext(16, 16)
    try:
        ctx.make_current()
        rctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        try:
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, rctx)
            pixel = np.zeros((1, 1, 3), np.uint8)
            mujoco.mjr_readPixels(pixel, None, mujoco.MjrRect(0, 0, 1, 1), rctx)
        finally:
            rctx.free()
    finally:
        ctx.free()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def check_gl() -> str:
    """Make sure MuJoCo can render headless here; return the backend name.

    EGL is used unless ``MUJOCO_GL`` says otherwise. MuJoCo fixes the backend
    when it is imported, so nothing can switch it inside this process: the
    error says how to fall back (``MUJOCO_GL=osmesa``) and which Debian
    packages provide the libraries.

    Raises:
        UsageError: no working GL backend (including an invalid ``MUJOCO_GL``).
    """
    backend = os.environ.get("MUJOCO_GL", "egl")
    if backend in _checked:
        return backend
    try:
        with warnings.catch_warnings():
            # A failing GLFW/GLX probe also warns; the error below says it once.
            warnings.simplefilter("ignore")
            mujoco = mujoco_module()
            backend = os.environ.get("MUJOCO_GL", "egl")
            _try_context(mujoco)
    except UsageError:
        raise  # MuJoCo itself is missing: that message names the extra
    except Exception as exc:  # noqa: BLE001 - any GL failure means the same to the user
        hint = _GL_HINT.format(tried=f"MUJOCO_GL={backend}", err=_first_line(exc))
        if backend != "osmesa":
            hint += " (or run with MUJOCO_GL=osmesa)"
        raise UsageError(hint) from None
    _checked[backend] = "ok"
    return backend
