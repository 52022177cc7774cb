"""Instance-id maps (``annotations/image_{id:06d}.npy``): the one loader and its cache.

Maps are memory-mapped (measured: a cached map costs little
memory and a lookup reads only the pages it touches), through ``mmap`` and
``np.frombuffer`` with each distinct ``.npy`` header parsed once, which costs
a fifth of ``np.load(mmap_mode="r")`` per file. The reader, the evaluator, the report and the
training rewards all load maps through :class:`MaskLoader`.

A caller that only looks up a few points per map (``unograsp eval``: about 20 per
640x480 map) asks for ``by_pixel=True`` and gets :class:`PixelMap` views, which read
each looked-up pixel with one ``os.pread``: measured on 3,785 maps with 14 points
each, 0.09-0.12 s of CPU against 0.20-0.41 s for mapping the files, whose every
first touch of a page is a page fault.
"""

from __future__ import annotations

import functools
import os
from collections import OrderedDict
from pathlib import Path

import numpy as np

from unograsp.unobench.layout import ANNOTATIONS, IMAGE_FOLDERS, image_stem


_HEADERS: dict[bytes, tuple] = {}  # raw .npy header -> (shape, fortran, dtype); maps of a bench share one


def _npy_header(read) -> tuple[tuple, bool, np.dtype, int]:
    """``(shape, fortran_order, dtype, data offset)`` of a ``.npy`` file read from its start by ``read(n)``."""
    import io

    from numpy.lib import format as npy

    head = read(12)
    major = head[6:7]
    size = 2 if major == b"\x01" else 4
    if len(head) < 8 + size or head[:6] != b"\x93NUMPY":
        raise ValueError("not a .npy file")
    header_len = int.from_bytes(head[8:8 + size], "little")
    raw = head + read(8 + size + header_len - len(head))
    known = _HEADERS.get(raw)
    if known is None:
        # numpy's own reader (a safe literal parse of the header), once per distinct header
        buf = io.BytesIO(raw)
        version = npy.read_magic(buf)
        read = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        known = _HEADERS[raw] = read(buf)
    return (*known, len(raw))


def _as_map(arr: np.ndarray) -> np.ndarray:
    """A map as lookups see it: a boolean map reads as 0/1 ints, as the released tool's ``astype(int)``."""
    return arr.astype(np.uint8) if arr.dtype.kind == "b" else arr


class PixelMap:
    """A 2-D ``.npy`` integer map on disk whose pixels are read one by one (``os.pread``).

    It offers what point lookups use (``shape``, ``ndim``, ``dtype``, ``item(y, x)``
    and ``[y, x]`` with in-bound ints) and is the whole array wherever numpy takes
    it (``np.asarray``), read then through :func:`_map_npy`. A boolean map reads as
    ``uint8`` 0/1, as :class:`MaskLoader`'s arrays do. The file stays open while
    the view lives.
    """

    __slots__ = ("path", "shape", "ndim", "dtype", "_fd", "_offset", "_size", "_steps", "_decode", "_array",
                 "_seen")

    def __init__(self, path: Path, fd: int, shape: tuple, fortran: bool, dtype: np.dtype, offset: int) -> None:
        self.path, self.shape, self.ndim, self._fd, self._offset = path, shape, 2, fd, offset
        self.dtype = np.dtype(np.uint8) if dtype.kind == "b" else dtype
        self._size = dtype.itemsize
        self._steps = (1, shape[0]) if fortran else (shape[1], 1)  # elements per row, per column
        if dtype.kind == "b":
            self._decode = lambda raw: int(raw != b"\0")
        elif dtype.itemsize == 1 and dtype.kind == "u":
            self._decode = lambda raw: raw[0]  # the common uint8 map, without from_bytes
        else:
            self._decode = functools.partial(int.from_bytes, byteorder="big" if dtype.byteorder == ">" else "little",
                                             signed=dtype.kind == "i")  # "|" (one byte) reads either way
        self._array = None
        self._seen: dict[int, int] = {}  # element index -> id: an image's queries name the same objects' points

    def item(self, y: int, x: int) -> int:
        """The id at row ``y``, column ``x``; both must be in bounds (lookups check that first)."""
        h, w = self.shape
        if not (0 <= y < h and 0 <= x < w):
            raise IndexError(f"pixel ({y}, {x}) outside a map of shape {self.shape}")
        at = y * self._steps[0] + x * self._steps[1]
        value = self._seen.get(at)
        if value is None:
            value = self._seen[at] = self._decode(os.pread(self._fd, self._size, self._offset + at * self._size))
        return value

    def __getitem__(self, key):
        if type(key) is tuple and len(key) == 2 and all(type(k) is int and k >= 0 for k in key):
            return self.item(*key)
        return np.asarray(self)[key]

    def __array__(self, dtype=None, copy=None):
        if self._array is None:
            self._array = _as_map(_map_npy(self.path))
        return self._array if dtype is None else self._array.astype(dtype)

    def __del__(self) -> None:
        fd, self._fd = getattr(self, "_fd", -1), -1
        if fd >= 0:
            os.close(fd)


def _pixel_map(path: Path) -> PixelMap | np.ndarray:
    """``path`` as a :class:`PixelMap` when it is a whole 2-D integer map; else what :func:`_map_npy` gives or raises.

    A file the pixel reader does not take (unopenable, too short, empty, of objects,
    not 2-D) goes through :func:`_map_npy`, so that it is refused or returned exactly as there.
    """
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return _map_npy(path)
    try:
        shape, fortran, dtype, offset = _npy_header(functools.partial(os.read, fd))
        count = shape[0] * shape[1] if len(shape) == 2 else 0
        if (count and not dtype.hasobject and dtype.kind in "iub"
                and os.fstat(fd).st_size >= offset + count * dtype.itemsize):
            view, fd = PixelMap(path, fd, shape, fortran, dtype, offset), -1  # the view owns the file now
            return view
    except (OSError, ValueError, EOFError):
        pass  # _map_npy below says what is wrong, in its words
    finally:
        if fd >= 0:
            os.close(fd)
    return _map_npy(path)


def _map_npy(path: Path) -> np.ndarray:
    """A ``.npy`` array, as a read-only ``np.frombuffer`` view of an ``mmap`` of its file.

    Cheaper per file than ``np.load(mmap_mode="r")`` (4,000 maps are 4,000
    opens): the header is parsed once per distinct header, and a lookup reads
    only the pages it touches.
    """
    import mmap

    with open(path, "rb") as fh:
        shape, fortran, dtype, offset = _npy_header(fh.read)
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
        by_pixel: give :class:`PixelMap` views (pixels read one by one; each keeps its
            file open while it lives) instead of mapped arrays, for callers that look up
            a few points per map.
    """

    def __init__(self, root: str | Path | None = None, max_cached: int = 256, by_pixel: bool = False) -> None:
        self.root = Path(root) if root is not None else None
        self.max_cached = max_cached
        self._read = _pixel_map if by_pixel else _map_npy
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
            arr = self._read(path)
        except FileNotFoundError:
            self.missing[key] = f"{path} (missing)"
            return None
        except (OSError, ValueError, EOFError) as exc:
            self.missing[key] = f"{path} (unreadable: {exc})"
            return None
        if arr.ndim != 2 or arr.dtype.kind not in "iub":
            self.missing[key] = f"{path} (not a 2-D integer map: shape {arr.shape}, dtype {arr.dtype})"
            return None
        arr = _as_map(arr)
        self.loads += 1
        self._cache[key] = arr
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return arr
