"""Instance-id maps (``annotations/image_{id:06d}.npy``): the one loader and its cache.

Maps are memory-mapped (as STACK.md measures: a cached map costs little
memory and a lookup reads only the pages it touches), through ``mmap`` and
``np.frombuffer`` with each distinct ``.npy`` header parsed once, which costs
a fifth of ``np.load(mmap_mode="r")`` per file. The reader, the evaluator, the report and the
training rewards all load maps through :class:`MaskLoader`.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from unograsp.unobench.layout import ANNOTATIONS, IMAGE_FOLDERS, image_stem


_HEADERS: dict[bytes, tuple] = {}  # raw .npy header -> (shape, fortran, dtype); maps of a bench share one


def _npy_header(fh) -> tuple[tuple, bool, np.dtype, int]:
    """``(shape, fortran_order, dtype, data offset)`` of an open ``.npy`` file."""
    import io

    from numpy.lib import format as npy

    head = fh.read(12)
    major = head[6:7]
    size = 2 if major == b"\x01" else 4
    if len(head) < 8 + size or head[:6] != b"\x93NUMPY":
        raise ValueError("not a .npy file")
    header_len = int.from_bytes(head[8:8 + size], "little")
    raw = head + fh.read(8 + size + header_len - len(head))
    known = _HEADERS.get(raw)
    if known is None:
        # numpy's own reader (a safe literal parse of the header), once per distinct header
        buf = io.BytesIO(raw)
        version = npy.read_magic(buf)
        read = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        known = _HEADERS[raw] = read(buf)
    return (*known, len(raw))


def _map_npy(path: Path) -> np.ndarray:
    """A ``.npy`` array, as a read-only ``np.frombuffer`` view of an ``mmap`` of its file.

    Cheaper per file than ``np.load(mmap_mode="r")`` (4,000 maps are 4,000
    opens): the header is parsed once per distinct header, and a lookup reads
    only the pages it touches.
    """
    import mmap

    with open(path, "rb") as fh:
        shape, fortran, dtype, offset = _npy_header(fh)
        if dtype.hasobject:
            raise ValueError("object arrays are not instance maps")
        count = 1
        for n in shape:
            count *= n
        if count == 0:
            return np.zeros(shape, dtype=dtype)
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    arr = np.frombuffer(buf, dtype=dtype, count=count, offset=offset)
    return arr.reshape(shape, order="F" if fortran else "C")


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
            arr = _map_npy(path)
        except FileNotFoundError:
            self.missing[key] = f"{path} (missing)"
            return None
        except (OSError, ValueError, EOFError) as exc:
            self.missing[key] = f"{path} (unreadable: {exc})"
            return None
        if arr.ndim != 2 or arr.dtype.kind not in "iub":
            self.missing[key] = f"{path} (not a 2-D integer map: shape {arr.shape}, dtype {arr.dtype})"
            return None
        if arr.dtype.kind == "b":
            arr = arr.astype(np.uint8)  # lookups then give ints, as the released tool's astype(int)
        self.loads += 1
        self._cache[key] = arr
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return arr
