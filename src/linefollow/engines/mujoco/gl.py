"""MuJoCo, imported lazily, and its offscreen GL: one line saying what to install when either fails.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is imported; headless machines need EGL
(Mesa's software rasteriser) or OSMesa, so EGL is chosen when the variable is unset. The floor's
texture filter is set on MuJoCo's GL texture (``set_texture_filter``), the one place this package
reaches into MuJoCo's renderer internals.
"""

from __future__ import annotations

import atexit
import os
import weakref

from linefollow.common.errors import LinefollowError
from linefollow.common.extras import install_hint

# The GL backend when MUJOCO_GL is unset: EGL renders without a display.
DEFAULT_GL = "egl"
GL_HINT = ("install Debian's libegl1 libgl1-mesa-dri (or libosmesa6 and set MUJOCO_GL=osmesa); "
           "scripts/gl-deps.sh does it")


class MujocoWarning(LinefollowError):
    """MuJoCo reported a warning (an unstable or ill-posed simulation: it resets silently)."""


def mujoco_module():
    """The ``mujoco`` module, with ``MUJOCO_GL`` defaulting to EGL; a one-line error when the
    extra is missing or the GL backend named is not one MuJoCo knows."""
    os.environ.setdefault("MUJOCO_GL", DEFAULT_GL)
    try:
        import mujoco
    except ImportError:
        raise LinefollowError(f"the MuJoCo engine needs mujoco: {install_hint('mujoco')}") from None
    except RuntimeError as exc:   # an invalid MUJOCO_GL
        raise LinefollowError(f"MuJoCo cannot render ({exc}): {GL_HINT}") from None
    return mujoco


# Renderers still open: closed before the interpreter's shutdown, when MuJoCo's own finaliser
# would find OSMesa's module already torn down (an ignored traceback at every exit).
_OPEN: weakref.WeakSet = weakref.WeakSet()


@atexit.register
def _close_open() -> None:
    for r in list(_OPEN):
        r.close()


def renderer(model, height: int, width: int):
    """An offscreen renderer of ``model``; a one-line error when no GL context can be made."""
    mujoco = mujoco_module()
    try:
        r = mujoco.Renderer(model, height, width)
        _OPEN.add(r)
        return r
    except Exception as exc:   # EGL/OSMesa missing: ImportError, RuntimeError, OpenGL's errors
        gl = os.environ.get("MUJOCO_GL", DEFAULT_GL)
        raise LinefollowError(f"MuJoCo cannot render with MUJOCO_GL={gl} "
                              f"({type(exc).__name__}): {GL_HINT}") from None


def set_texture_filter(model, renderer, texture: str, name: str) -> None:
    """Bilinear (``linear``) or nearest sampling of ``texture``, without mipmaps.

    MuJoCo builds every texture with trilinear mipmapping and offers no setting for it, which
    blurs a one-row camera's line edges. This sets the filter on MuJoCo's GL texture, through the
    renderer's private ``_gl_context`` and ``_mjr_context`` (mujoco 4.2.0, pinned in the extra):
    the one use of MuJoCo internals in the package; check it when the pin moves.
    """
    from OpenGL import GL

    mujoco = mujoco_module()
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, texture)
    f = GL.GL_LINEAR if name == "linear" else GL.GL_NEAREST
    renderer._gl_context.make_current()
    GL.glBindTexture(GL.GL_TEXTURE_2D, int(renderer._mjr_context.texture[tid]))
    GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, f)
    GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, f)
