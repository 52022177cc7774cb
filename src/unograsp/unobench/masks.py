"""Instance-id maps (``annotations/image_{id:06d}.npy``): the one loader and its cache.

Maps are memory-mapped when the file allows it (``np.load(mmap_mode="r")``,
as STACK.md measures: a cached map costs little memory and a lookup reads
only the pages it touches). The reader, the evaluator, the report and the
training rewards all load maps through :class:`MaskLoader`.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from unograsp.unobench.layout import ANNOTATIONS, IMAGE_FOLDERS, image_stem


class MaskLoader:
    """Instance maps loaded at most once while cached, by image id (under ``root``) or by path.

    A file that is missing or unreadable is remembered (``missing``: key ->
    reason) and reported once, never raised: one bad map must not stop an
    evaluation of thousands of queries.

    Args:
        root: the folder of ``image_{id:06d}.npy`` maps (needed for lookups by id).
        max_cached: how many maps to keep; callers visit queries grouped by
            image, so a small cache already loads each map once.
    """

    def __init__(self, root: str | Path | None = None, max_cached: int = 256) -> None:
        self.root = Path(root) if root is not None else None
        self.max_cached = max_cached
        self.missing: dict[int | str, str] = {}
        self.loads = 0
        self._cache: OrderedDict[int | str, np.ndarray] = OrderedDict()

    def path(self, image_id: int) -> Path:
        """The map file of one image id under ``root``."""
        if self.root is None:
            raise ValueError("MaskLoader without a root folder loads by path only")
        return self.root / f"{image_stem(image_id)}.{IMAGE_FOLDERS[ANNOTATIONS]}"

    def __call__(self, image_id: int) -> np.ndarray | None:
        """The map of ``image_id``, or None when its file is missing or unreadable."""
        return self._get(image_id, lambda: self.path(image_id))

    def load(self, path: str | Path) -> np.ndarray | None:
        """The map stored at ``path``, or None when it is missing or unreadable."""
        return self._get(str(path), lambda: Path(path))

    def _get(self, key: int | str, where) -> np.ndarray | None:
        cached = self._cache.get(key)
        if cached is not None:
            self._cache.move_to_end(key)
            return cached
        if key in self.missing:
            return None
        path = where()
        try:
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
            except ValueError:  # a layout mmap cannot serve
                arr = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            self.missing[key] = f"{path} (missing)"
            return None
        except (OSError, ValueError, EOFError) as exc:
            self.missing[key] = f"{path} (unreadable: {exc})"
            return None
        if arr.ndim != 2 or arr.dtype.kind not in "iub":
            self.missing[key] = f"{path} (not a 2-D integer map: shape {arr.shape}, dtype {arr.dtype})"
            return None
        self.loads += 1
        self._cache[key] = arr
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return arr
