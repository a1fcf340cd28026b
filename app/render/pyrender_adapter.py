"""The one place that reaches into pyrender's private state, for what its public API
cannot do (pyrender 0.1.45, its last release; ``tests/test_render3d.py`` checks these
still work, so an upgrade that breaks them fails there, not in the window):

* rewrite an uploaded primitive's vertex or instance buffer in place (a pose change
  without re-uploading the mesh);
* render with a multisample count of one's own (pyrender always asks for 4x) and
  rebuild the framebuffers when it is switched;
* release an EGL context from a thread, and free one renderer without
  ``eglTerminate`` killing every other renderer of the process.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The pyrender release these internals were read from.
PYRENDER_VERSION = "0.1.45"


def reset_framebuffers(renderer: Any) -> None:
    """Make an OffscreenRenderer rebuild its framebuffers on the next frame (pyrender
    rebuilds them when their recorded size mismatches): after multisampling changes."""
    renderer._renderer._main_fb_dims = (None, None)


def render_with_samples(renderer: Any, scene: Any, samples: int, flags: Any) -> tuple:
    """``renderer.render(scene, flags)`` with framebuffers of ``samples`` samples (0:
    no multisampling) when this render makes them (the first, or after
    :func:`reset_framebuffers`).

    pyrender 0.1.45 always makes 4x multisampled framebuffers; the sample count is
    swapped into the call it makes them with (``pyrender.renderer``'s
    ``glRenderbufferStorageMultisample``) only for the duration of this render, so no
    other pyrender renderer of the process is affected.
    """
    import pyrender.renderer as pr

    original = pr.glRenderbufferStorageMultisample

    def storage(target, _samples, fmt, width, height):
        return original(target, samples, fmt, width, height)

    pr.glRenderbufferStorageMultisample = storage
    try:
        return renderer.render(scene, flags=flags)
    finally:
        pr.glRenderbufferStorageMultisample = original


def upload_vertices(renderer: Any, prim: Any, data: np.ndarray) -> None:
    """Rewrite an uploaded primitive's vertex buffer in place (same layout and count:
    positions, normals, colours interleaved, as pyrender packs them). A primitive not
    yet uploaded takes the new data with it on the next render."""
    if renderer is None or getattr(prim, "_vaid", None) is None:
        prim.positions = data[:, 0:3].astype(float)
        prim.normals = data[:, 3:6].astype(float)
        if data.shape[1] >= 10 and prim.color_0 is not None:
            prim.color_0 = data[:, 6:10].astype(float)
        return
    from OpenGL.GL import GL_ARRAY_BUFFER, glBindBuffer, glBufferSubData

    renderer._platform.make_current()
    glBindBuffer(GL_ARRAY_BUFFER, prim._buffers[0])
    glBufferSubData(GL_ARRAY_BUFFER, 0, data.nbytes, data)
    glBindBuffer(GL_ARRAY_BUFFER, 0)


def upload_instances(renderer: Any, prim: Any) -> None:
    """Rewrite an uploaded primitive's instance-matrix buffer in place.

    pyrender (0.1.45, its last release) uploads ``Primitive.poses`` once, when the
    primitive first enters a context, into its second buffer; it has no public way
    to update them. A primitive not yet uploaded needs nothing: its new poses go up
    with it on the next render.
    """
    if renderer is None or getattr(prim, "_vaid", None) is None:
        return
    from OpenGL.GL import GL_ARRAY_BUFFER, GL_DYNAMIC_DRAW, glBindBuffer, glBufferData

    data = np.ascontiguousarray(np.transpose(prim.poses, (0, 2, 1)), dtype=np.float32)
    renderer._platform.make_current()
    glBindBuffer(GL_ARRAY_BUFFER, prim._buffers[1])
    glBufferData(GL_ARRAY_BUFFER, data.nbytes, data, GL_DYNAMIC_DRAW)
    glBindBuffer(GL_ARRAY_BUFFER, 0)


def release_current(r: Any) -> None:
    """Make no context current on this thread after a frame: an EGL context current on
    one thread cannot be made current on another (EGL_BAD_ACCESS), and the window
    renders on its render thread (:mod:`app.workers.render_service`) while a test or a script
    may render the same renderer from its own."""
    platform = getattr(r, "_platform", None)
    if type(platform).__name__ != "EGLPlatform" or platform._egl_display is None:
        return
    from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent

    eglMakeCurrent(platform._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)


def delete_offscreen(r: Any) -> None:
    """Free an OffscreenRenderer without breaking the process's other ones.

    pyrender's EGL platform ends ``delete`` with ``eglTerminate`` on the display, which
    every EGL context of the process shares: closing one renderer would kill the
    others (seen here: the next render failed in eglMakeCurrent, EGL_BAD_DISPLAY).
    So for EGL only the context is destroyed and the display stays initialised.
    """
    platform = getattr(r, "_platform", None)
    if type(platform).__name__ != "EGLPlatform":
        r.delete()
        return
    from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

    platform.make_current()
    r._renderer.delete()
    display, context = platform._egl_display, platform._egl_context
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
    if context is not None:
        eglDestroyContext(display, context)
    platform._egl_context = platform._egl_display = None  # its __del__ must not terminate
    r._renderer = r._platform = None
