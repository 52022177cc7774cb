"""Offscreen rendering: RGB, metric depth, the visible instance map and amodal masks.

Per view there are two full-frame renders: a shaded RGB one, and one with
per-geom ID colours whose colour buffer is the instance map and whose depth
buffer is the scene depth (read together by ``mjr_readPixels``). Each
object's amodal mask and own depth come from a depth-only render in which
every other geom is moved to a hidden group and the camera frustum is cut
down to the object's projected box, so the render costs a few hundred pixels
instead of a full frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .builder import ZFAR, ZNEAR
from .gl import mujoco_module
from .layout import CameraSpec
from .physics import world_aabb

HIDDEN = 5  # the group every other geom goes to for an object's own render


@dataclass
class RenderedView:
    rgb: np.ndarray | None  # HxWx3 uint8 (None when not asked for)
    depth: np.ndarray  # HxW float32 metres, 0 = background / beyond far
    instance_map: np.ndarray  # HxW int32, 0 = background or bin
    amodal: dict[int, tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]]  # id -> (bbox, mask, depth)
    fixed_pixels: int = 0  # visible pixels the object's own render missed (added to its amodal mask)


def _metric_depth(raw: np.ndarray, extent: float) -> np.ndarray:
    """Reverse-Z depth buffer (0 = far) -> planar camera z in metres, 0 where nothing was drawn."""
    near, far = np.float32(ZNEAR * extent), np.float32(ZFAR * extent)
    c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
    d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
    out = d / (raw.astype(np.float64) + c)
    out[raw <= 0] = 0.0
    return out.astype(np.float32)


class Renderer:
    """One GL context for a worker's lifetime; a render context per model (scene).

    Call :meth:`close` when done (GL resources are not freed by the GC in time).
    """

    def __init__(self, width: int, height: int, shadows: bool = True):
        mujoco = mujoco_module()
        self.mujoco = mujoco
        self.width, self.height = width, height
        self.shadows = shadows
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._ctx = None
        self._model = None
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED

    def set_model(self, model) -> None:
        mujoco = self.mujoco
        self._gl.make_current()
        if self._ctx is not None:
            self._ctx.free()
        self._model = model
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scn = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        flags = mujoco.mjtRndFlag
        for f, on in ((flags.mjRND_SHADOW, self.shadows), (flags.mjRND_REFLECTION, False),
                      (flags.mjRND_SKYBOX, False), (flags.mjRND_FOG, False), (flags.mjRND_HAZE, False)):
            self.scn.flags[f] = on

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ passes
    def _update(self, data, cam_id: int) -> None:
        self.cam.fixedcamid = cam_id
        self.mujoco.mjv_updateScene(self._model, data, self.opt, None, self.cam, self.mujoco.mjtCatBit.mjCAT_ALL,
                                    self.scn)

    def _segment(self, on: bool) -> None:
        flags = self.mujoco.mjtRndFlag
        self.scn.flags[flags.mjRND_SEGMENT] = on
        self.scn.flags[flags.mjRND_IDCOLOR] = on

    def _read(self, w: int, h: int, rgb: bool, depth: bool):
        rect = self.mujoco.MjrRect(0, 0, w, h)
        self.mujoco.mjr_render(rect, self.scn, self._ctx)
        cbuf = np.empty((h, w, 3), np.uint8) if rgb else None
        dbuf = np.empty((h, w), np.float32) if depth else None
        self.mujoco.mjr_readPixels(cbuf, dbuf, rect, self._ctx)
        # GL rows run bottom-up.
        return (cbuf[::-1] if rgb else None), (dbuf[::-1] if depth else None)

    def _segid_to_instance(self, geom_inst: np.ndarray) -> np.ndarray:
        n = self.scn.ngeom
        lut = np.zeros(n + 1, dtype=np.int32)
        geom_type = self.mujoco.mjtObj.mjOBJ_GEOM
        for g in self.scn.geoms[:n]:
            if g.segid >= 0 and g.objtype == geom_type:
                lut[g.segid + 1] = geom_inst[g.objid]
        return lut

    def _project_box(self, data, geoms: np.ndarray, cam: CameraSpec) -> tuple[int, int, int, int] | None:
        """Pixel box (x0, y0, x1, y1) covering the geoms' boxes, or None when nothing is in frame."""
        lo, hi = world_aabb(self._model, data, geoms)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        T = cam.pose_opencv()
        pc = (corners - T[:3, 3]) @ T[:3, :3]
        w, h = self.width, self.height
        if np.any(pc[:, 2] <= ZNEAR):
            return 0, 0, w, h
        fx, fy, cx, cy = cam.intrinsics(w, h)
        u = fx * pc[:, 0] / pc[:, 2] + cx + 0.5  # +0.5: continuous coordinates, pixel u spans [u, u+1)
        v = fy * pc[:, 1] / pc[:, 2] + cy + 0.5
        x0, x1 = max(0, int(np.floor(u.min())) - 1), min(w, int(np.ceil(u.max())) + 1)
        y0, y1 = max(0, int(np.floor(v.min())) - 1), min(h, int(np.ceil(v.max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def _crop_render(self, data, cam_id: int, box: tuple[int, int, int, int]) -> np.ndarray:
        x0, y0, x1, y1 = box
        w, h = self.width, self.height
        self._update(data, cam_id)
        for c in (self.scn.camera[0], self.scn.camera[1]):  # mono renders average the two eyes
            tf = c.frustum_top
            c.frustum_top = tf * (1 - 2 * y0 / h)
            c.frustum_bottom = tf * (1 - 2 * y1 / h)
            c.frustum_center = tf * (x0 + x1 - w) / h
        _, raw = self._read(x1 - x0, y1 - y0, rgb=False, depth=True)
        return raw

    def render_rgb(self, data, camera, width: int, height: int, opt=None) -> np.ndarray:
        """A shaded RGB image of the state from any ``MjvCamera`` (a free one too), at most the buffer's size.

        It reads model and data only (``robot run --animate`` films executions with it between physics steps).
        """
        mujoco = self.mujoco
        mujoco.mjv_updateScene(self._model, data, opt or self.opt, None, camera, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scn)
        self._segment(False)
        rgb, _ = self._read(min(width, self.width), min(height, self.height), rgb=True, depth=False)
        return np.ascontiguousarray(rgb)

    def render(self, data, cam_id: int, cam: CameraSpec, geom_inst: np.ndarray,
               object_geoms: dict[int, np.ndarray], rgb: bool = True, amodal: bool = True) -> RenderedView:
        """Render one view of the current state.

        ``rgb=False`` skips the shaded frame (its shadow pass is most of a view's cost) and
        ``amodal=False`` the per-object renders, for a caller that reads only depth and instances;
        what is rendered is the same pixels either way.
        """
        model = self._model
        extent = float(model.stat.extent)
        w, h = self.width, self.height
        self._update(data, cam_id)
        colour = None
        if rgb:
            self._segment(False)
            colour, _ = self._read(w, h, rgb=True, depth=False)
        self._segment(True)
        seg, raw = self._read(w, h, rgb=True, depth=True)
        code = seg[:, :, 0].astype(np.int32) | (seg[:, :, 1].astype(np.int32) << 8) | (seg[:, :, 2].astype(np.int32) << 16)
        lut = self._segid_to_instance(geom_inst)
        instance_map = lut[np.clip(code, 0, len(lut) - 1)]
        depth = _metric_depth(raw, extent)

        masks = {}
        fixed = 0
        saved = model.geom_group.copy()
        try:
            model.geom_group[:] = HIDDEN
            for oid, geoms in (object_geoms.items() if amodal else ()):
                box = self._project_box(data, geoms, cam)
                if box is None:
                    continue
                model.geom_group[geoms] = 0
                raw_o = self._crop_render(data, cam_id, box)
                model.geom_group[geoms] = HIDDEN
                x0, y0, x1, y1 = box
                mask = raw_o > 0
                d_o = _metric_depth(raw_o, extent)
                # The visible pixels belong to the silhouette by definition; the
                # cropped projection can differ from the full one by a rounding at
                # the very edge, so they are added with the scene depth.
                vis = instance_map[y0:y1, x0:x1] == oid
                extra = vis & ~mask
                fixed += int(extra.sum())
                d_o[extra] = depth[y0:y1, x0:x1][extra]
                mask |= vis
                if not mask.any():
                    continue
                ys, xs = np.nonzero(mask)
                ty0, ty1, tx0, tx1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
                m = mask[ty0:ty1, tx0:tx1]
                d = np.where(m, d_o[ty0:ty1, tx0:tx1], np.inf).astype(np.float32)
                masks[oid] = ((x0 + int(tx0), y0 + int(ty0), x0 + int(tx1), y0 + int(ty1)), m, d)
        finally:
            model.geom_group[:] = saved
        self._segment(False)
        colour = None if colour is None else np.ascontiguousarray(colour)
        return RenderedView(rgb=colour, depth=depth, instance_map=instance_map, amodal=masks, fixed_pixels=fixed)
