"""pybullet_data's procedural random objects, re-exported so MuJoCo reads them.

The OBJ files carry groups and materials MuJoCo's loader trips over, and one
has NaN vertices; trimesh reads them, we check the geometry, apply the URDF's
scale and write a binary STL into the cache once.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unograsp.errors import require

from .assets import Asset
from .cache import atomic_write_bytes, cache_dir, file_key

MAX_EXTENT_M = 0.2


class AssetLoadError(RuntimeError):
    """An asset that cannot be built (the scene is retried with other objects)."""


def exported_mesh(asset: Asset) -> str:
    """The cached STL for a pybullet random object (exported on first use).

    Raises:
        AssetLoadError: the mesh is empty, not finite or of an absurd size.
    """
    out = cache_dir() / "pybullet" / f"{Path(asset.path).stem}-{file_key(asset.path, asset.scale)}.stl"
    if out.is_file():
        return str(out)
    trimesh = require("trimesh", "sim")
    try:
        mesh = trimesh.load(asset.path, force="mesh", process=True)
    except Exception as exc:  # noqa: BLE001 - any reader failure means "skip this one"
        raise AssetLoadError(f"{asset.key}: trimesh cannot read it ({exc})") from None
    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if len(v) < 4 or len(mesh.faces) < 4 or not np.all(np.isfinite(v)):
        raise AssetLoadError(f"{asset.key}: empty or non-finite mesh")
    mesh.apply_scale(asset.scale)
    ext = mesh.extents
    if ext.max() > MAX_EXTENT_M or ext.min() < 0.002:
        raise AssetLoadError(f"{asset.key}: size {np.round(ext, 3).tolist()} m out of range")
    atomic_write_bytes(out, mesh.export(file_type="stl"))
    return str(out)
