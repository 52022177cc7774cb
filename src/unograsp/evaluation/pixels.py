"""Instance-map pixels for the evaluator, read with ``os.pread`` instead of numpy.

The NLP evaluation reads a few dozen pixels of each 640x480 map, each map
once. Importing numpy for that costs more start-up than the reads themselves, so :class:`PixelMaps` reads the
``.npy`` header of a plain map (a 2-D C- or Fortran-ordered integer array,
the header exactly as numpy writes it) and then one pixel per point at its
byte offset. Any other file (missing, short, boolean, another header) is
handed to :class:`~unograsp.unobench.masks.MaskLoader`, the one loader,
imported only then, so that what is missing or unreadable, and why, is
decided by one piece of code.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

from unograsp.unobench.layout import image_stem

# The header numpy's format 1.0 writes for a 2-D integer array (the spaces pad it to 64 bytes).
_HEADER = re.compile(rb"\{'descr': '([<>|=])([iu])([1248])', 'fortran_order': (False|True), "
                     rb"'shape': \(([0-9]+), ([0-9]+)\), \} *\n", re.ASCII)
_ORDER = {b"<": "little", b"|": "little", b">": "big", b"=": sys.byteorder}


class PixelMap:
    """One open instance map: ``shape`` and ``item(y, x)``, as :func:`unograsp.traces.parse_nlp` reads maps.

    Each row (a column for Fortran order) is read whole on its first use, one
    ``pread`` for all the points on it; ``text_memo`` is the parser's own
    record of what coordinate strings read.
    """

    is_pixel_map = True

    def __init__(self, fd: int, shape: tuple[int, int], fortran: bool, itemsize: int, order: str, signed: bool,
                 offset: int) -> None:
        self._fd = fd
        self.shape = shape
        self._fortran = fortran
        self._size = itemsize
        self._order = order
        self._signed = signed
        self._offset = offset
        self._line = (shape[0] if fortran else shape[1]) * itemsize  # bytes of one row (column)
        self._lines: dict[int, bytes] = {}
        # For the parser: per offset, coordinate strings -> id (see unograsp.traces.parse_nlp).
        self.text_memo: dict[tuple, dict] = {}

    def item(self, y: int, x: int) -> int:
        """The id at row ``y``, column ``x`` (both inside ``shape``)."""
        line, k = (x, y) if self._fortran else (y, x)
        data = self._lines.get(line)
        if data is None:
            data = self._lines[line] = os.pread(self._fd, self._line, self._offset + line * self._line)
        if self._size == 1 and not self._signed:
            return data[k]
        return int.from_bytes(data[k * self._size:(k + 1) * self._size], self._order, signed=self._signed)

    def __del__(self) -> None:
        fd, self._fd = self._fd, -1
        if fd >= 0:
            os.close(fd)


class PixelMaps:
    """Instance maps by image id under ``root``, as :class:`PixelMap` (or a numpy array for odd files).

    Has the evaluator's loader interface: called with an image id it gives
    the map or None, and ``missing`` says which files could not be used.
    """

    def __init__(self, root: str | Path, max_open: int = 4) -> None:
        self.root = Path(root)
        self._folder = os.fspath(self.root)
        self._open: dict[int, Any] = {}
        self._max_open = max_open
        self._fallback = None
        self._headers: dict[bytes, tuple | None] = {}

    @property
    def missing(self) -> dict:
        """Key -> reason of every map that could not be used (MaskLoader's record)."""
        return self._fallback.missing if self._fallback is not None else {}

    def __call__(self, image_id: int) -> Any:
        known = self._open.get(image_id)
        if known is not None:
            return known
        found = self._plain(image_id) if type(image_id) is int and image_id >= 0 else None
        if found is None:
            found = self._loader()(image_id)
            if found is None:
                return None
        if len(self._open) >= self._max_open:
            del self._open[next(iter(self._open))]  # maps are visited image by image: the oldest is done
        self._open[image_id] = found
        return found

    def _loader(self):
        if self._fallback is None:
            from unograsp.unobench.masks import MaskLoader

            self._fallback = MaskLoader(self.root)
        return self._fallback

    def _plain(self, image_id: int) -> PixelMap | None:
        """The map as a PixelMap when its file is a plain, complete 2-D integer ``.npy``; else None."""
        path = f"{self._folder}/{image_stem(image_id)}.npy"  # the name MaskLoader.path gives
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return None
        try:
            head = os.pread(fd, 256, 0)
            if head[:8] != b"\x93NUMPY\x01\x00":
                raise ValueError
            end = 10 + int.from_bytes(head[8:10], "little")
            raw = head[10:end]
            if len(raw) != end - 10:
                raise ValueError
            info = self._headers.get(raw, False)
            if info is False:
                m = _HEADER.fullmatch(raw)
                info = self._headers[raw] = None if m is None else (
                    (int(m[5]), int(m[6])), m[4] == b"True", int(m[3]), _ORDER[m[1]], m[2] == b"i")
            if info is None:
                raise ValueError
            shape, fortran, size, order, signed = info
            if shape[0] == 0 or shape[1] == 0 or os.fstat(fd).st_size < end + shape[0] * shape[1] * size:
                raise ValueError
        except (OSError, ValueError):
            os.close(fd)
            return None
        return PixelMap(fd, shape, fortran, size, order, signed, end)
