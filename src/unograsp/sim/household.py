"""One-time preparation of the textured household models, and loading them as MjSpec.

The packaged models carry 2048² textures (slow to decode and upload on every
scene) and semi-transparent collision boxes in a visible geom group. Once per
machine, each model is compiled alone with its textures shrunk into the cache;
the ones that fail to load in this MuJoCo are recorded and skipped, and the
rest get a visual bounding box and a colour word from the texels their mesh
actually uses. The result is an index file in the cache.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .assets import Asset, household_candidates, household_colour_hint
from .cache import atomic_write_bytes, cache_dir, file_key
from .colours import dominant_colour_word
from .gl import mujoco_module

TEXTURE_SIZE = 256  # objects cover ~100 px at 640x480; 256² keeps the labels legible
COLLISION_GROUP = 3  # hidden by default: collision parts are never drawn
INDEX_VERSION = 5
MAX_EXTENT_M = 0.26  # larger models do not fit a 0.40 x 0.30 m bin sensibly


@dataclass(frozen=True)
class HouseholdModel:
    """A household asset that loads, with what its preparation found."""

    asset: Asset
    colour: str
    textures: dict[str, str]  # texture name -> shrunk file in the cache
    half_extent: tuple[float, float, float]
    center: tuple[float, float, float]  # of the visual box, in the attached body's frame


def _shrink_texture(src: Path) -> str:
    from PIL import Image

    out = cache_dir() / "textures" / f"{file_key(src, TEXTURE_SIZE)}.png"
    if not out.is_file():
        with Image.open(src) as im:
            im = im.convert("RGB")
            if max(im.size) > TEXTURE_SIZE:
                im = im.resize((TEXTURE_SIZE, TEXTURE_SIZE), Image.Resampling.BOX)
            buf = io.BytesIO()
            im.save(buf, format="PNG", optimize=False)
        atomic_write_bytes(out, buf.getvalue())
    return str(out)


def load_spec(xml: str, textures: dict[str, str] | None = None):
    """Load a household MJCF as an MjSpec ready to attach.

    File paths become absolute (the spec is attached into another one),
    textures point at the shrunk copies, collision parts move to a hidden
    group, reflections are turned off (an extra render pass each) and the
    very stiff packaged contact settings are reset to MuJoCo's defaults,
    which are stable at our larger time step.
    """
    mujoco = mujoco_module()
    spec = mujoco.MjSpec.from_file(xml)
    base = spec.modelfiledir or os.path.dirname(xml)
    for t in spec.textures:
        if textures and t.name in textures:
            t.file = textures[t.name]
        elif t.file:
            t.file = os.path.join(base, spec.texturedir or "", t.file)
    for m in spec.meshes:
        if m.file:
            m.file = os.path.join(base, spec.meshdir or "", m.file)
    spec.meshdir = ""
    spec.texturedir = ""
    for mat in spec.materials:
        mat.reflectance = 0.0
    for g in spec.geoms:
        g.solref = [0.02, 1.0]
        g.solimp = [0.9, 0.95, 0.001, 0.5, 2.0]
        if g.contype == 0 and g.conaffinity == 0:
            g.group = 0
        else:
            g.group = COLLISION_GROUP
            g.rgba = [0.5, 0.5, 0.5, 0.0]
    return spec


def object_body(spec):
    """The body to attach: the one named ``object``, else the first body with geoms."""
    body = spec.body("object")
    if body is not None:
        return body
    for b in spec.bodies:
        if b.name != "world" and len(b.geoms):
            return b
    raise ValueError("no body with geoms")


def _prepare_one(asset: Asset) -> dict:
    mujoco = mujoco_module()
    probe = mujoco.MjSpec.from_file(asset.path)
    base = Path(probe.modelfiledir or os.path.dirname(asset.path)) / (probe.texturedir or "")
    textures = {t.name: _shrink_texture(base / t.file) for t in probe.textures if t.file}
    spec = load_spec(asset.path, textures)
    root = mujoco.MjSpec()
    root.copy_during_attach = True
    frame = root.worldbody.add_body(name="o").add_frame()
    frame.attach_body(object_body(spec), "a_", "")
    model = root.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lo, hi, texels = np.full(3, np.inf), np.full(3, -np.inf), []
    for g in range(model.ngeom):
        if model.geom_group[g] == COLLISION_GROUP:
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mid = model.geom_dataid[g]
            adr, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            v = model.mesh_vert[adr:adr + n] @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            texels.append(_mesh_texels(model, mid, model.geom_matid[g]))
        else:
            v = data.geom_xpos[g] + np.array([[-1], [1]]) * model.geom_rbound[g]
        lo, hi = np.minimum(lo, v.min(0)), np.maximum(hi, v.max(0))
    half = (hi - lo) / 2
    if not np.all(np.isfinite(half)) or half.max() * 2 > MAX_EXTENT_M or half.min() < 0.003:
        raise ValueError(f"visual size {np.round(2 * half, 3).tolist()} m out of range")
    pix = np.concatenate([t for t in texels if len(t)]) if any(len(t) for t in texels) else np.zeros((0, 3))
    if len(pix) == 0:  # untextured: the material or geom colour
        vis = np.flatnonzero(model.geom_group != COLLISION_GROUP)
        pix = np.array([model.mat_rgba[model.geom_matid[g]][:3] if model.geom_matid[g] >= 0
                        else model.geom_rgba[g][:3] for g in vis])
    # A recoloured copy says its colour in its name ("green_ketchup"); trust that over the texels.
    colour = household_colour_hint(Path(asset.path).parent.name) or dominant_colour_word(pix)
    return {"colour": colour, "textures": textures,
            "half_extent": [round(float(x), 5) for x in half],
            "center": [round(float(x), 5) for x in (hi + lo) / 2]}


SAMPLES_PER_MESH = 4000


def _mesh_texels(model, mesh_id: int, mat_id: int) -> np.ndarray:
    """The texture colours the mesh shows, sampled in proportion to surface area.

    One sample per triangle centroid, repeated by the triangle's share of the
    area: vertex-based sampling would let a finely meshed detail (a book's
    page edges) outvote a large plain face (its black cover).
    """
    if mat_id < 0 or model.mesh_texcoordnum[mesh_id] == 0:
        return np.zeros((0, 3))
    tex = int(model.mat_texid[mat_id].max())
    if tex < 0:
        return np.zeros((0, 3))
    w, h, nc = model.tex_width[tex], model.tex_height[tex], model.tex_nchannel[tex]
    img = model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + w * h * nc].reshape(h, w, nc)[:, :, :3]
    fadr, fnum = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
    faces = model.mesh_face[fadr:fadr + fnum]
    ftex = model.mesh_facetexcoord[fadr:fadr + fnum]
    vert = model.mesh_vert[model.mesh_vertadr[mesh_id]:][faces]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(vert[:, 1] - vert[:, 0], vert[:, 2] - vert[:, 0]), axis=1)
    uv = model.mesh_texcoord[model.mesh_texcoordadr[mesh_id]:][ftex].mean(axis=1)
    if not len(area) or area.sum() <= 0:
        return np.zeros((0, 3))
    reps = np.rint(area / area.sum() * SAMPLES_PER_MESH).astype(int)
    uv = np.repeat(uv, reps, axis=0)
    x = np.clip((uv[:, 0] % 1.0) * w, 0, w - 1).astype(int)
    y = np.clip((uv[:, 1] % 1.0) * h, 0, h - 1).astype(int)
    return img[y, x].astype(np.float64) / 255.0


def _index_path(candidates: tuple[Asset, ...]) -> Path:
    mujoco = mujoco_module()
    key = f"{INDEX_VERSION}|{mujoco.__version__}|{TEXTURE_SIZE}|" + "|".join(a.key for a in candidates)
    import hashlib

    return cache_dir() / f"household-index-{hashlib.sha1(key.encode()).hexdigest()[:12]}.json"


@lru_cache(maxsize=1)
def household_models() -> tuple[HouseholdModel, ...]:
    """The household models that load here, prepared once and read from the cache after."""
    candidates = household_candidates()
    if not candidates:
        return ()
    path = _index_path(candidates)
    index = None
    if path.is_file():
        try:
            index = json.loads(path.read_text())
        except json.JSONDecodeError:
            index = None
        if index is not None and not all(Path(f).is_file() for e in index.values() if "textures" in e
                                         for f in e["textures"].values()):
            index = None  # someone cleaned the texture cache
    if index is None:
        index = {}
        for asset in candidates:
            try:
                index[asset.key] = _prepare_one(asset)
            except Exception as exc:  # noqa: BLE001 - a model that will not load is skipped, with why
                index[asset.key] = {"skipped": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}
        atomic_write_bytes(path, json.dumps(index, indent=1, sort_keys=True).encode())
    out = []
    for asset in candidates:
        e = index.get(asset.key, {})
        if "skipped" in e or "colour" not in e:
            continue
        out.append(HouseholdModel(asset, e["colour"], dict(e["textures"]), tuple(e["half_extent"]),
                                  tuple(e["center"])))
    return tuple(out)


def skipped_household() -> dict[str, str]:
    """Household models that did not load here, with the reason (for the run summary)."""
    candidates = household_candidates()
    path = _index_path(candidates) if candidates else None
    if path is None or not path.is_file():
        return {}
    index = json.loads(path.read_text())
    return {k: v["skipped"] for k, v in index.items() if "skipped" in v}
