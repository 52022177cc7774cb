"""A built benchmark as a modelled camera and segmenter would see it: a degraded copy, made offline.

:func:`degrade_bench` copies a benchmark folder and adds what a sensor and a
segmenter model (:mod:`unograsp.sim.perception`) observe of each image:
``observed_depth/`` and ``observed_annotations/`` plus
``meta_data/perception.json``. The ideal ``annotations/`` and ``depth/``,
the GT and the records are copied unchanged, so labels stay ideal and
``unograsp infer`` feeds the reasoners the observation. Each image goes
through :func:`unograsp.unobench.perceived.observe_image`, the step
:class:`~unograsp.unobench.perceived.PerceivedBench` takes in memory (the seed
of its scene and view, :func:`unograsp.sim.perception.view_seed`, the seed
``generate --sensor/--segmenter`` uses), so a copy read back holds the bytes
``PerceivedBench`` gives, on every machine.

Differences from generating with the models: the bench stores depth in whole
millimetres and holds no amodal masks, so "mostly hidden" objects are not
known to the segmenter's miss model (only small ones are missed).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError
from unograsp.runs import fingerprint, listing_digest, read_identity, write_bytes_atomic, write_json_atomic

DONE_FILE = "degrade_config.json"  # written last: a copy without it is unfinished


def degrade_identity(source: Path, perception_name: str) -> dict[str, Any]:
    """What a degraded copy depends on: the source's files (names and sizes), the perception, the versions.

    The models' own source files are hashed too, so a changed model is never mistaken for the one
    that made a copy (the package version alone does not move with every commit).
    """
    from unograsp.runs import file_digest
    from unograsp.sim import perception, segmenter, sensor
    from unograsp.unobench import layout, perceived
    from unograsp.versions import versions

    top = sorted(p.name for p in source.iterdir() if p.is_file())
    models = {Path(m.__file__).name: file_digest(m.__file__) for m in (sensor, segmenter, perception, perceived)}
    return fingerprint(command="degrade", perception=perception_name, models=models,
                       source=listing_digest(source, [*layout.IMAGE_FOLDERS, layout.META]),
                       source_top=top, versions=versions(("unograsp", "numpy", "opencv-python-headless", "scipy")))


def is_current(out: Path, source: Path, perception_name: str) -> bool:
    """Whether ``out`` is a finished copy of ``source`` under this perception (safe to reuse)."""
    return (out / DONE_FILE).is_file() and read_identity(out / DONE_FILE) == degrade_identity(source, perception_name)


def degrade_bench(source: str | os.PathLike, out: str | os.PathLike, perception: Any,
                  progress=None) -> dict[str, Any]:
    """Copy the benchmark ``source`` to ``out`` with each image's observation under ``perception``.

    Args:
        source: a built benchmark folder (read only).
        out: the new folder; must not exist, be empty, or be an earlier copy of this function's.
        perception: a :class:`unograsp.sim.perception.Perception` (or its name).
        progress: called once per image, if given.

    Returns:
        {"images", "segments_not_identity", "invalid_depth_share"}.

    Raises:
        UsageError: a bad folder (not a benchmark, out inside source or the other way round,
            out not empty and not an earlier copy).
    """
    from unograsp.scene import encode_png
    from unograsp.sim.perception import Perception, is_identity, parse_perception, segments_to_json
    from unograsp.unobench import layout
    from unograsp.unobench.perceived import observe_image
    from unograsp.unobench.reader import UnoBench
    from unograsp.unobench.writer import depth_mm, encode_instance_map

    if not isinstance(perception, Perception):
        try:
            perception = parse_perception(perception)
        except ValueError as exc:
            raise UsageError(f"--perception: {exc}") from None
    src, dst = Path(source).resolve(), Path(out).resolve()
    bench = UnoBench(src)
    if dst == src or src in dst.parents or dst in src.parents:
        raise UsageError(f"--out {out}: must lie outside the benchmark {source} (and not hold it)")
    if dst.exists() and any(dst.iterdir()) and not (dst / DONE_FILE).is_file():
        raise UsageError(f"--out {out}: not empty and not a degraded copy; choose another folder")
    if (dst / DONE_FILE).is_file():  # an earlier copy (ours) is replaced whole: no stale file survives
        import shutil

        shutil.rmtree(dst)
    skip_meta = {layout.PERCEPTION_FILE}
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src)
        if not path.is_file() or rel.parts[0] in layout.OBSERVED_FOLDERS or rel.name == DONE_FILE:
            continue
        if rel.parts[0] == layout.META and rel.name in skip_meta:
            continue
        target = dst / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(target, path.read_bytes(), durable=False)
    if perception.segmenter != "ideal":
        (dst / layout.OBSERVED_ANNOTATIONS).mkdir(parents=True, exist_ok=True)
    if perception.sensor != "ideal" and (src / layout.DEPTH).is_dir():
        (dst / layout.OBSERVED_DEPTH).mkdir(parents=True, exist_ok=True)
    images: dict[str, dict[str, Any]] = {}
    invalid, pixels, moved = 0, 0, 0
    for iid in sorted(bench.mapping):
        if perception.is_ideal:
            break
        seen_depth, seen_map, mapping = observe_image(bench, iid, perception)
        row: dict[str, Any] = {"perception": perception.name}
        if perception.segmenter != "ideal":
            data = encode_instance_map(seen_map)
            write_bytes_atomic(layout.image_path(dst, layout.OBSERVED_ANNOTATIONS, iid), data, durable=False)
            if not is_identity(mapping):
                row["segments"] = segments_to_json(mapping)
                moved += 1
        if perception.sensor != "ideal" and seen_depth is not None:
            data = encode_png(depth_mm(seen_depth))
            write_bytes_atomic(layout.image_path(dst, layout.OBSERVED_DEPTH, iid), data, durable=False)
            invalid += int((seen_depth == 0).sum())
            pixels += int(seen_depth.size)
        images[str(iid)] = row
        if progress is not None:
            progress()
    if images:
        write_json_atomic(dst / layout.META / layout.PERCEPTION_FILE,
                          {"perception": [perception.name], "images": images}, sort_keys=True)
    result = {"images": len(images), "segments_not_identity": moved,
              "invalid_depth_share": round(invalid / pixels, 6) if pixels else None}
    write_json_atomic(dst / DONE_FILE, {"identity": degrade_identity(src, perception.name),
                                        "perception": perception.to_dict(), "source": str(src), "result": result},
                      sort_keys=True)
    return result

