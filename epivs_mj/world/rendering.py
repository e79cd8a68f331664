"""Off-screen rendering of the named cameras: one ``mujoco.Renderer`` per image size, reused.

Backend. MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported; this module (and
``world``) set it to ``egl`` if it is unset before importing mujoco. ``select_backend`` then checks
that an off-screen context can really be made (EGL, else OSMesa when the user did not pin one) and
raises ``RenderBackendError`` with a one-line fix naming the missing system package otherwise.

Vision settings. For the ``onboard`` camera shadows, reflections, skybox, haze and fog are off
and the off-screen buffer has no multisampling (``model.vis.quality.offsamples = 0``), so the
image is the plain pinhole projection of the textures the corner tracker expects.
"""

from __future__ import annotations

import os

_USER_GL = os.environ.get("MUJOCO_GL")
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

_FIX = {
    "egl": "install libegl1 and libgl1-mesa-dri (apt-get install libegl1 libgl1-mesa-dri)",
    "osmesa": "install libosmesa6 (apt-get install libosmesa6)",
    "glfw": "GLFW needs a display; use MUJOCO_GL=egl or osmesa for off-screen rendering",
}


class RenderBackendError(RuntimeError):
    """No OpenGL backend could make an off-screen context; the message names the fix."""


def _context_class(backend: str) -> type:
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext


def _probe(backend: str) -> None:
    ctx = _context_class(backend)(16, 16)
    ctx.free()


_SELECTED: str | None = None


def select_backend() -> str:
    """Name of a working off-screen backend ('egl' or 'osmesa'); raise RenderBackendError if none.

    Honours ``MUJOCO_GL`` when the user set it; otherwise tries EGL, then OSMesa.
    """
    global _SELECTED
    if _SELECTED is not None:
        return _SELECTED
    wanted = os.environ.get("MUJOCO_GL", "egl").lower()
    candidates = [wanted] if _USER_GL else ["egl", "osmesa"]
    errors = []
    for name in candidates:
        try:
            _probe(name)
        except Exception as exc:  # noqa: BLE001 - any failure means "not this backend"
            errors.append(f"{name}: {type(exc).__name__}: {exc} -> {_FIX.get(name, '')}")
            continue
        _use_backend(name)
        _SELECTED = name
        return name
    raise RenderBackendError("no off-screen OpenGL backend works; " + " | ".join(errors))


def _use_backend(name: str) -> None:
    """Make mujoco.Renderer create contexts of ``name`` even if mujoco was imported first."""
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", name) != name:
        gl_context.GLContext = _context_class(name)
    os.environ["MUJOCO_GL"] = name


def vision_scene_option() -> mujoco.MjvOption:
    """Default visualisation options (geom groups 0-2, no sites, no decor)."""
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0
    return opt


class Renderer:
    """Renders the named cameras of one MjModel off-screen; lazily creates one renderer per size.

    ``render`` returns uint8 RGB (H, W, 3); ``render_gray`` uint8 (H, W).
    """

    VISION_CAMERAS = ("onboard",)

    def __init__(self, model: mujoco.MjModel):
        self.backend = select_backend()
        self.model = model
        model.vis.quality.offsamples = 0
        model.vis.quality.shadowsize = 0
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._option = vision_scene_option()

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        key = (width, height)
        if key not in self._renderers:
            # Each renderer's off-screen buffer is its image size: every frame clears the whole
            # buffer, and the model's 1280x960 (for overview videos) cost a 640x480 frame 10-15%
            # on a software renderer. The images are the same.
            vis = self.model.vis.global_
            saved = vis.offwidth, vis.offheight
            vis.offwidth, vis.offheight = width, height
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height, width)
            except Exception as exc:  # noqa: BLE001
                raise RenderBackendError(
                    f"cannot create a {width}x{height} renderer with MUJOCO_GL={self.backend}: "
                    f"{exc} -> {_FIX.get(self.backend, '')}") from exc
            finally:
                vis.offwidth, vis.offheight = saved
        return self._renderers[key]

    def size(self, camera: str) -> tuple[int, int]:
        """(width, height) of ``camera``: its resolution if set (onboard), else 640x480."""
        cid = self.model.camera(camera).id
        w, h = (int(v) for v in self.model.cam_resolution[cid])
        return (w, h) if w > 1 and h > 1 else (640, 480)

    def render(self, data: mujoco.MjData, camera: str = "onboard",
               size: tuple[int, int] | None = None) -> np.ndarray:
        """uint8 RGB (H, W, 3) image of the named ``camera`` for the state in ``data``."""
        width, height = size or self.size(camera)
        r = self._renderer(width, height)
        r.update_scene(data, camera=camera, scene_option=self._option)
        flags = r.scene.flags
        if camera in self.VISION_CAMERAS:
            for f in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                      mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_HAZE,
                      mujoco.mjtRndFlag.mjRND_FOG):
                flags[f] = 0
        return r.render()

    def render_with_depth(self, data: mujoco.MjData, camera: str = "onboard",
                          size: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rgb, depth) of ONE render pass: ``render``'s uint8 RGB (H, W, 3), and the metric depth
        float32 (H, W) of the same pixels (m along the optical axis, the plane distance of an
        OpenGL z-buffer; the far clipping plane where nothing was drawn).

        The depth is read back from the framebuffer that ``render`` just drew and is converted the
        way ``mujoco.Renderer.render`` converts depth renders (reversed Z, ``mjDEPTH_ZEROFAR``),
        then flipped upside down like the RGB rows, so that depth[i, j] belongs to rgb[i, j].
        """
        rgb = self.render(data, camera, size)
        width, height = size or self.size(camera)
        r = self._renderer(width, height)
        if r._gl_context:
            r._gl_context.make_current()
        raw = np.empty((height, width), dtype=np.float32)
        mujoco.mjr_readPixels(None, raw, r._rect, r._mjr_context)
        extent = self.model.stat.extent
        znear = np.float32(self.model.vis.map.znear * extent)
        zfar = np.float32(self.model.vis.map.zfar * extent)
        d = raw.astype(np.float64)
        if r.scene.camera[0].orthographic:
            d = zfar - d * (zfar - znear)
        else:  # as mujoco.Renderer.render: the reversed-Z perspective mapping, undone
            c_coef = -(zfar + znear) / (zfar - znear)
            d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
            c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
            d_coef = np.float32(-0.5) * d_coef
            d = d_coef / (d + c_coef)
        depth = d.astype(np.float32)
        if r._gl_context:  # EGL / OSMesa / GLFW images come bottom row first, as the RGB did
            depth = np.ascontiguousarray(depth[::-1])
        return rgb, depth

    def render_gray(self, data: mujoco.MjData, camera: str = "onboard") -> np.ndarray:
        """uint8 grayscale (H, W) image, ITU-R BT.601 luma of ``render``."""
        return to_gray(self.render(data, camera))

    def close(self) -> None:
        """Free every GL context."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """uint8 grayscale (H, W) from uint8 RGB (H, W, 3): 0.299 R + 0.587 G + 0.114 B."""
    g = rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    return np.clip(np.rint(g), 0, 255).astype(np.uint8)
