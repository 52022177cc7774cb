"""The released UNOBench folder (spec §4): its names, record type, the one reader and the one writer.

- :mod:`~unograsp.unobench.layout`: file names, folders, splits and settings;
- :mod:`~unograsp.unobench.records`: :class:`Record` and the VQA record writer;
- :mod:`~unograsp.unobench.reader`: :class:`UnoBench`, the reader;
- :mod:`~unograsp.unobench.writer`: :class:`BenchWriter`, the writer;
- :mod:`~unograsp.unobench.masks`: :class:`MaskLoader`, the instance-map loader and its cache.
"""

from unograsp.unobench.layout import SETTINGS, SPLITS, UnoBenchError, image_file, image_path, image_stem
from unograsp.unobench.masks import MaskLoader
from unograsp.unobench.reader import UnoBench
from unograsp.unobench.records import Record
from unograsp.unobench.writer import BenchWriter

__all__ = ["SETTINGS", "SPLITS", "BenchWriter", "MaskLoader", "Record", "UnoBench", "UnoBenchError", "image_file",
           "image_path", "image_stem"]
