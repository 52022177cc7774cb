"""Depth sensor models: what a real RGB-D camera returns for a rendered depth image.

A renderer gives exact planar depth at every pixel. A real camera gives depth
with axial noise that grows with distance, invalid pixels (0) along depth
discontinuities and on surfaces it cannot measure, and values on a grid. The
models here turn an ideal depth image into such an observation; labels never
read it (spec §8: labels come from the ideal amodal masks).

Models (``SENSORS``):

- ``ideal``: the rendered depth unchanged (non-finite values become 0).
- ``stereo``: a passive stereo pair like the ZED 2 (120 mm baseline). Depth is
  ``f·b / d`` for a disparity ``d`` measured with noise ``σ_d``, so the axial
  noise is ``σ_z = z²·σ_d / (f·b)``; the disparity noise is correlated over the
  matching window. Invalid: the occlusion shadow (background the right camera
  cannot see, a band on the left of every foreground edge as wide as the
  disparity step), matching failures at edges, saturated (specular) pixels,
  and blobs on dark or untextured surfaces. Disparity is quantised to 1/16 px
  (semi-global matching's sub-pixel grid).
- ``structured_light``: an active camera like the Kinect v1 or a RealSense in
  its short range (projector 75 mm beside the camera). Axial noise after
  Nguyen, Izadi and Lovell, "Modeling Kinect sensor noise for improved 3D
  reconstruction and tracking" (3DIMPVT 2012), at incidence near 0°:
  ``σ_z = 1.2 mm + 1.9 mm · (z − 0.4 m)² / m²``. Invalid: the projector's
  shadow (same geometry as the stereo shadow), the mixed "flying" pixels on
  both sides of an edge that the firmware removes, saturated pixels and
  blobs on dark (IR-absorbing) surfaces. Disparity is quantised to 1/8 px
  and depth to whole millimetres (the uint16 mm output).

Every model is a pure function of its inputs and ``seed``: the same seed gives
the same bytes on every machine. Only numpy and OpenCV are used, so a built
benchmark can be degraded offline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A depth step counts as a discontinuity above this many metres (a 1 cm step already breaks
# matching windows and mixes returns at an edge).
EDGE_STEP_M = 0.01


@dataclass(frozen=True)
class SensorModel:
    """The parameters of one sensor model (units in the names).

    Attributes:
        name: the model's name in ``SENSORS``.
        baseline_m: distance between the two cameras (stereo) or camera and projector (structured
            light); sets the shadow width ``f·b·(1/z_front − 1/z_back)`` and the disparity scale.
        disparity_noise_px: σ_d of the disparity (stereo only; 0 uses ``axial_noise``).
        noise_a_m, noise_b_m, noise_z0_m: axial noise ``a + b·(z − z0)²`` in metres (structured light).
        noise_corr_px: the noise's correlation length in pixels (the matching or pattern window).
        disparity_step_px: the disparity quantum (0 for none).
        depth_step_m: the output depth quantum (0 for none).
        edge_fail_p: the chance that a pixel within ``edge_width_px`` of a step fails (stereo: the
            matching window straddles two depths); 1 removes them all (the firmware's flying-pixel filter).
        edge_width_px: how far from a step the edge failures reach.
        dark_level: grey level (0..255) below which a surface counts as dark.
        texture_std: grey-level standard deviation over a 7x7 window below which a surface counts
            as untextured (0: texture does not matter, as for a camera that projects its own).
        hole_fraction: share of a dark or untextured surface that is lost, in blobs.
        hole_blob_px: blob size (the smoothing of the blob field) in pixels.
        saturated_level: every channel at or above this grey level counts as a specular highlight.
    """

    name: str
    baseline_m: float
    disparity_noise_px: float = 0.0
    noise_a_m: float = 0.0
    noise_b_m: float = 0.0
    noise_z0_m: float = 0.0
    noise_corr_px: float = 1.0
    disparity_step_px: float = 0.0
    depth_step_m: float = 0.0
    edge_fail_p: float = 0.0
    edge_width_px: int = 1
    dark_level: float = 0.0
    texture_std: float = 0.0
    hole_fraction: float = 0.0
    hole_blob_px: float = 4.0
    saturated_level: int = 256


# ZED 2: 120 mm baseline (Stereolabs datasheet). σ_d = 0.3 px is a typical semi-global-matching
# sub-pixel error on real images; with f ≈ 600 px it gives ≈ 2.7 mm at 0.8 m, the size measured
# on bins. The matching window of about 7 px correlates the noise over a few pixels.
STEREO = SensorModel(
    name="stereo", baseline_m=0.12, disparity_noise_px=0.3, noise_corr_px=2.5,
    disparity_step_px=1.0 / 16.0, edge_fail_p=0.5, edge_width_px=1,
    dark_level=25.0, texture_std=1.0, hole_fraction=0.08, hole_blob_px=6.0, saturated_level=250,
)

# Kinect v1: 75 mm projector-camera baseline, noise after Nguyen et al. 2012 (σ_z in metres
# 0.0012 + 0.0019·(z − 0.4)²), disparity on a 1/8 px grid, output in whole millimetres.
STRUCTURED_LIGHT = SensorModel(
    name="structured_light", baseline_m=0.075, noise_a_m=0.0012, noise_b_m=0.0019, noise_z0_m=0.4,
    noise_corr_px=1.0, disparity_step_px=1.0 / 8.0, depth_step_m=0.001, edge_fail_p=1.0,
    edge_width_px=1, dark_level=20.0, texture_std=0.0, hole_fraction=0.3, hole_blob_px=4.0,
    saturated_level=250,
)

SENSORS: dict[str, SensorModel | None] = {"ideal": None, "stereo": STEREO, "structured_light": STRUCTURED_LIGHT}


def axial_noise_m(model: SensorModel, z_m: np.ndarray, fx: float) -> np.ndarray:
    """The standard deviation of the depth error at depth ``z_m`` (metres), per the model."""
    z = np.asarray(z_m)
    if not np.issubdtype(z.dtype, np.floating):
        z = z.astype(np.float64)
    if model.disparity_noise_px > 0:
        return z * z * model.disparity_noise_px / (fx * model.baseline_m)
    return model.noise_a_m + model.noise_b_m * (z - model.noise_z0_m) ** 2


def degrade_depth(name: str, depth_m: np.ndarray, rgb: np.ndarray | None, fx: float, fy: float,
                  cx: float, cy: float, seed: int) -> np.ndarray:
    """The depth image sensor ``name`` would return for the ideal ``depth_m``.

    Args:
        name: a key of ``SENSORS``.
        depth_m: (H, W) planar depth in metres; 0 or non-finite is invalid and stays so.
        rgb: (H, W, 3) uint8 colour of the same view (holes follow dark, shiny and plain
            surfaces); None skips the colour-driven holes.
        fx, fy, cx, cy: pinhole intrinsics in pixels (fx sets the disparity scale).
        seed: the random seed (see :func:`unograsp.sim.perception.perception_seed`).

    Returns:
        (H, W) float32 metres, 0 where invalid.

    Raises:
        ValueError: an unknown sensor name or an image of the wrong shape.
    """
    if name not in SENSORS:
        raise ValueError(f"unknown sensor {name!r} (known: {', '.join(SENSORS)})")
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth.shape}")
    if rgb is not None and np.asarray(rgb).shape[:2] != depth.shape:
        raise ValueError(f"rgb shape {np.asarray(rgb).shape} does not match depth {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    z = np.where(valid, depth, np.float32(0))  # float32 throughout: the grid is far coarser than its precision
    model = SENSORS[name]
    if model is None:
        return z.astype(np.float32)
    rngs = [np.random.default_rng([int(seed) & (2**64 - 1), k]) for k in range(4)]
    f_b = float(fx) * model.baseline_m
    invalid = ~valid
    invalid |= shadow_mask(z, valid, f_b)
    invalid |= _edge_failures(z, valid, model, rngs[0])
    if rgb is not None:
        invalid |= _surface_holes(np.asarray(rgb), model, rngs[1])
    noisy = z + axial_noise_m(model, z, fx) * _correlated_normal(z.shape, model.noise_corr_px, rngs[2])
    if model.disparity_step_px > 0:
        disp = f_b / np.maximum(noisy, 1e-6)
        disp = np.maximum(np.rint(disp / model.disparity_step_px), 1) * model.disparity_step_px
        noisy = f_b / disp
    if model.depth_step_m > 0:
        noisy = np.rint(noisy / model.depth_step_m) * model.depth_step_m
    out = np.where(invalid | (noisy <= 0), np.float32(0), noisy)
    return out.astype(np.float32, copy=False)


def shadow_mask(z_m: np.ndarray, valid: np.ndarray, f_b: float) -> np.ndarray:
    """Pixels the second camera (or projector), ``b`` to the right (+x), cannot see.

    A point at column x and depth z appears in the second view at ``x − f·b/z``.
    It is hidden there when a pixel further right lands at or left of it: a
    nearer surface, whose larger shift covers it. The hidden pixels form a band
    on the left (−x) side of each foreground edge, as wide as the disparity step.
    Invalid pixels neither hide nor are hidden.

    Args:
        z_m: (H, W) depth in metres.
        valid: (H, W) bool, where ``z_m`` is a measurement.
        f_b: focal length in pixels times baseline in metres.
    """
    h, w = z_m.shape
    x = np.arange(w, dtype=np.float32)[None, :]
    # Invalid pixels land at +inf so they hide nothing; the running minimum from the right is then
    # the leftmost landing position of everything to the right of each pixel.
    land = np.where(valid, x - np.float32(f_b) / np.where(valid, z_m, np.float32(1)), np.float32(np.inf))
    right_min = np.minimum.accumulate(land[:, ::-1], axis=1)[:, ::-1]
    nearest_right = np.full_like(land, np.inf)
    nearest_right[:, :-1] = right_min[:, 1:]
    # A quarter-pixel margin keeps a flat or sloped surface (landing positions in order) from
    # shadowing itself through rounding.
    return valid & (nearest_right < land - 0.25)


def step_edges(z_m: np.ndarray, valid: np.ndarray, step_m: float = EDGE_STEP_M) -> np.ndarray:
    """Pixels next to (4-neighbour) a depth step over ``step_m`` or an invalid pixel, on both sides."""
    edge = np.zeros(z_m.shape, dtype=bool)
    for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                 ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
        jump = valid[a] & valid[b] & (np.abs(z_m[a] - z_m[b]) > step_m)
        edge[a] |= jump
        edge[b] |= jump
    return edge


def _edge_failures(z: np.ndarray, valid: np.ndarray, model: SensorModel, rng: np.random.Generator) -> np.ndarray:
    if model.edge_fail_p <= 0:
        return np.zeros(z.shape, dtype=bool)
    edge = step_edges(z, valid)
    if model.edge_width_px > 1:
        import cv2

        k = 2 * model.edge_width_px - 1
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    if model.edge_fail_p >= 1:
        return edge & valid
    return edge & valid & (rng.random(z.shape) < model.edge_fail_p)


def _grey(rgb: np.ndarray) -> np.ndarray:
    c = rgb.astype(np.float32)
    return 0.299 * c[..., 0] + 0.587 * c[..., 1] + 0.114 * c[..., 2]


def _surface_holes(rgb: np.ndarray, model: SensorModel, rng: np.random.Generator) -> np.ndarray:
    """Saturated pixels, and blobs over a share of the dark or untextured surfaces."""
    import cv2

    grey = _grey(rgb)
    holes = np.all(rgb >= model.saturated_level, axis=-1)
    weak = grey < model.dark_level
    if model.texture_std > 0:
        mean = cv2.blur(grey, (7, 7))
        var = cv2.blur(grey * grey, (7, 7)) - mean * mean
        weak |= np.sqrt(np.maximum(var, 0)) < model.texture_std
    if model.hole_fraction > 0 and weak.any():
        # A smooth random field thresholded at its (1 − fraction) quantile: blobs, not salt.
        field = _blob_field(grey.shape, model.hole_blob_px, rng)
        from statistics import NormalDist

        holes |= weak & (field > NormalDist().inv_cdf(1.0 - model.hole_fraction))
    return holes


def _blob_field(shape: tuple[int, int], blob_px: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth field of unit variance with blobs about ``blob_px`` wide, drawn on a grid 4x coarser.

    Blobs several pixels wide need no per-pixel draw: a quarter-resolution
    field, smoothed and scaled up, has the same look at a sixteenth of the cost.
    """
    import cv2

    h, w = shape
    small = (max(1, -(-h // 4)), max(1, -(-w // 4)))
    coarse = _correlated_normal(small, max(1.0, blob_px / 4.0), rng).astype(np.float32)
    field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    sd = float(field.std())
    return field / sd if sd > 0 else field


def _correlated_normal(shape: tuple[int, int], corr_px: float, rng: np.random.Generator) -> np.ndarray:
    """Standard normal noise (unit variance per pixel) smoothed over ``corr_px`` pixels."""
    import cv2

    noise = rng.standard_normal(shape, dtype=np.float32)
    if corr_px <= 1.0:
        return noise
    sigma = float(corr_px)
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
    # The blur's variance gain for unit white noise is 1 / (4π σ²) (continuous limit); rescale
    # by the measured one so the per-pixel σ stays what the model says.
    return smooth / np.float32(_blur_gain(sigma))


_GAINS: dict[float, float] = {}


def _blur_gain(sigma: float) -> float:
    """The standard deviation of OpenCV's Gaussian blur of unit white noise (exact, from the kernel)."""
    if sigma not in _GAINS:
        import cv2

        k = cv2.getGaussianKernel(int(round(sigma * 8 + 1)) | 1, sigma).ravel().astype(np.float64)
        _GAINS[sigma] = float(np.sqrt((k ** 2).sum()) ** 2)  # 2-D kernel is the outer product
    return _GAINS[sigma]
