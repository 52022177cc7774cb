"""The released UNOBench folder (spec §4): its names, record type, the one reader and the one writer.

- :mod:`~unograsp.unobench.layout`: file names, folders, splits and settings;
- :mod:`~unograsp.unobench.records`: :class:`Record` and the VQA record writer;
- :mod:`~unograsp.unobench.reader`: :class:`UnoBench`, the reader;
- :mod:`~unograsp.unobench.gt`: :func:`read_gt`, the GT file reader;
- :mod:`~unograsp.unobench.writer`: :class:`BenchWriter`, the writer;
- :mod:`~unograsp.unobench.masks`: :class:`MaskLoader`, the instance-map loader and its cache.

The names below load their module on first use, so that reading a GT file
(``unograsp eval``) does not pay for numpy and the scene model.
"""

from __future__ import annotations

import importlib

from unograsp.unobench.layout import SETTINGS, SPLITS, UnoBenchError, image_file, image_path, image_stem

_LAZY = {"MaskLoader": "masks", "UnoBench": "reader", "Record": "records", "BenchWriter": "writer", "read_gt": "gt"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"unograsp.unobench.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'unograsp.unobench' has no attribute {name!r}")


__all__ = ["SETTINGS", "SPLITS", "BenchWriter", "MaskLoader", "Record", "UnoBench", "UnoBenchError", "image_file",
           "image_path", "image_stem", "read_gt"]
