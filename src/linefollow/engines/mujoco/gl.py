"""MuJoCo, imported lazily, and its offscreen GL: one line saying what to install when either fails.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is imported; headless machines need EGL
(Mesa's software rasteriser) or OSMesa, so EGL is chosen when the variable is unset. The floor's
texture filter is set on MuJoCo's GL texture (``set_texture_filter``), the one place this package
reaches into MuJoCo's renderer internals.
"""

from __future__ import annotations

import atexit
import os
import queue
import sys
import threading
import weakref
from concurrent.futures import Future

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
    if "mujoco" not in sys.modules:   # once imported, its backend is chosen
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


class _Worker:
    """One daemon thread running the calls given to it in order. (Not a ThreadPoolExecutor:
    that refuses work once the interpreter begins to exit, and closing a renderer is such work;
    a daemon thread still runs while the atexit handlers do.)"""

    def __init__(self, name: str):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        threading.Thread(target=self._loop, name=name, daemon=True).start()

    def _loop(self) -> None:
        while True:
            fut, fn, args = self._calls.get()
            try:
                fut.set_result(fn(*args))
            except BaseException as exc:   # handed to the caller, raised there
                fut.set_exception(exc)

    def call(self, fn, *args):
        fut: Future = Future()
        self._calls.put((fut, fn, args))
        return fut.result()


class OffscreenRenderer:
    """MuJoCo's offscreen renderer on a thread of its own.

    A GL context is current on one thread at a time (EGL refuses another), and a caller may
    render from several (the ROS sim node resets the robot in its service thread): every GL call
    runs on this one thread.
    """

    def __init__(self, model, height: int, width: int, texture_filter: str):
        self._thread = _Worker("mujoco-gl")
        self._model = model
        self._r = self._thread.call(self._make, height, width, texture_filter)
        _OPEN.add(self)

    def _make(self, height: int, width: int, texture_filter: str):
        mujoco = mujoco_module()
        try:
            r = mujoco.Renderer(self._model, height, width)
        except Exception as exc:   # EGL/OSMesa missing: ImportError, RuntimeError, OpenGL's errors
            gl = os.environ.get("MUJOCO_GL", "unset: mujoco was imported before linefollow")
            raise LinefollowError(f"MuJoCo cannot render with MUJOCO_GL={gl} "
                                  f"({type(exc).__name__}): {GL_HINT}") from None
        if texture_filter != "mipmap":
            set_texture_filter(self._model, r, "floor", texture_filter)
        return r

    def _render(self, data, camera: int):
        self._r.update_scene(data, camera=camera)
        return self._r.render()

    def render(self, data, camera: int):
        """The (H, W, 3) RGB image of ``camera`` in ``data``."""
        return self._thread.call(self._render, data, camera)

    def close(self) -> None:
        if self._r is not None:
            self._thread.call(self._r.close)
            self._r = None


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
