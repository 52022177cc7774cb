"""The one writer of a UNOBench folder (spec §4): the builder and the smoke bench both write through it.

Per-image files arrive as encoded bytes (the builder encodes them in its
workers), everything else as JSON values. JSON is written with one shared
encoder (``ensure_ascii=False``, one value per line in ``.jsonl``), so the
same rows always give the same bytes.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from unograsp.runs import write_bytes_atomic, write_text_atomic
from unograsp.unobench import layout

# json.dumps(obj, ensure_ascii=False) builds a new encoder per call; one shared
# encoder with the same settings writes the same bytes without that cost.
_JSON = json.JSONEncoder(ensure_ascii=False)


def write_json(path: Path, obj: Any) -> None:
    """One JSON value and a newline (written to a temporary name and renamed: never half a file)."""
    write_text_atomic(path, _JSON.encode(obj) + "\n")


def write_jsonl(path: Path, rows: Iterable[dict]) -> None:
    """One JSON value per line (written to a temporary name and renamed)."""
    write_text_atomic(path, "".join(_JSON.encode(r) + "\n" for r in rows))


def encode_instance_map(instance_map: np.ndarray) -> bytes:
    """An instance map as the bytes of its ``.npy`` file (int32)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(instance_map).astype(np.int32, copy=False))
    return buf.getvalue()


def depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> uint16 millimetres (the depth/ PNGs), 0 for invalid or out of range."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.where(np.isfinite(d) & (d > 0), np.rint(d * 1000.0), 0)
    mm[mm > 65535] = 0
    return mm.astype(np.uint16)


class BenchWriter:
    """Writes the files of one benchmark folder under ``root``.

    Args:
        root: the benchmark folder (created).
        all_folders: create every per-image folder and meta_data/ now, as a
            build does; otherwise a folder appears with its first file (an
            empty depth/ would say "depth expected" to the reader).
    """

    def __init__(self, root: str | Path, all_folders: bool = True) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        for sub in (*layout.IMAGE_FOLDERS, layout.META) if all_folders else ():
            (self.root / sub).mkdir(exist_ok=True)

    def image_file(self, folder: str, image_id: int, data: bytes) -> None:
        """One per-image file ('images', 'images_som', 'annotations' or 'depth'), already encoded."""
        path = layout.image_path(self.root, folder, image_id)
        path.parent.mkdir(exist_ok=True)
        write_bytes_atomic(path, data, durable=False)  # renamed into place: a stopped build leaves no part

    def gt(self, split: str, rows: list[dict]) -> None:
        """``{split}_GT.json``."""
        write_json(self.root / layout.gt_name(split), rows)

    def records(self, name: str, rows: list[dict]) -> None:
        """A VQA file named by :func:`~unograsp.unobench.layout.records_name`."""
        write_jsonl(self.root / name, rows)

    def meta(self, name: str, obj: Any) -> None:
        """One ``meta_data/`` file."""
        (self.root / layout.META).mkdir(exist_ok=True)
        write_json(self.root / layout.META / name, obj)
