"""The fixed geometry of a scene: the bin and the two cameras, with their jitter.

Kept apart from the MuJoCo building so that camera poses and intrinsics can
be computed (and tested) without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BinSpec:
    """A box-shaped bin; the floor's top face is z = 0.

    Attributes:
        half_x, half_y: inner half sizes in metres.
        wall_height: inner wall height above the floor.
        wall: wall thickness. floor: floor thickness (thick: fast objects
            tunnel through thin floors).
    """

    half_x: float = 0.20
    half_y: float = 0.15
    wall_height: float = 0.12
    wall: float = 0.03
    floor: float = 0.06


@dataclass(frozen=True)
class CameraSpec:
    """One camera: where it is, what it looks at and its vertical field of view."""

    name: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float  # degrees

    def rotation_mujoco(self) -> np.ndarray:
        """3x3 camera-to-world rotation, MuJoCo convention (x right, y up, looking along -z)."""
        pos, tgt = np.asarray(self.pos, float), np.asarray(self.target, float)
        fwd = tgt - pos
        fwd /= np.linalg.norm(fwd)
        up = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
        right = np.cross(fwd, up)
        right /= np.linalg.norm(right)
        cam_up = np.cross(right, fwd)
        return np.stack([right, cam_up, -fwd], axis=1)

    def pose_opencv(self) -> np.ndarray:
        """4x4 camera-to-world pose, OpenCV convention (x right, y down, z forward)."""
        T = np.eye(4)
        T[:3, :3] = self.rotation_mujoco() @ np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = self.pos
        return T

    def intrinsics(self, width: int, height: int) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in pixels; pixel (u, v) is the centre of column u, row v."""
        fy = 0.5 * height / np.tan(np.radians(self.fovy) / 2)
        return float(fy), float(fy), (width - 1) / 2.0, (height - 1) / 2.0


VIEW_NAMES = ("top", "tilt")


def cameras(names: list[str], rng: np.random.Generator, bin_spec: BinSpec, aspect: float,
            top_height: float | None = None) -> list[CameraSpec]:
    """The requested cameras, each jittered a little (a few cm, a few degrees) per scene.

    The field of view is chosen so that the whole bin stays in frame for the
    image's aspect ratio. Jitter is drawn for both views whatever is
    requested, so that ``--views top`` and ``--views top,tilt`` see the same
    top camera. ``top_height`` moves the top camera up (robot scenes: about 0.8 m).
    """
    j = rng.uniform(-1.0, 1.0, size=(2, 4))
    half_w = max(bin_spec.half_y, bin_spec.half_x / aspect) + bin_spec.wall + 0.02
    out = []
    for name in names:
        if name == "top":
            h = (0.62 if top_height is None else top_height) + 0.04 * j[0, 0]
            fovy = 2 * np.degrees(np.arctan(half_w / (h - bin_spec.wall_height)))
            out.append(CameraSpec("top", (0.02 * j[0, 1], 0.02 * j[0, 2], h), (0.02 * j[0, 1], 0.02 * j[0, 2] + 1e-3 * j[0, 3], 0.0), float(fovy)))
        elif name == "tilt":
            tilt = np.radians(38 + 6 * j[1, 0])
            yaw = np.radians(8 * j[1, 1])
            dist = 0.64 + 0.04 * j[1, 2]
            pos = (dist * np.sin(tilt) * np.sin(yaw), -dist * np.sin(tilt) * np.cos(yaw), dist * np.cos(tilt))
            out.append(CameraSpec("tilt", tuple(float(p) for p in pos), (0.0, 0.02 + 0.01 * j[1, 3], 0.02), 44.0))
        else:
            raise ValueError(f"unknown view {name!r}")
    return out
