"""Helpers shared by several test modules (imported as ``support``; pytest puts tests/ on the path)."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path


def shared_data_dir() -> Path:
    """The MetaGraspNet annotation files: $UNOGRASP_SHARED_DATA, else shared/ beside the checkout."""
    override = os.environ.get("UNOGRASP_SHARED_DATA")
    if override:
        return Path(override)
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "metagraspnet_text"


@functools.lru_cache(maxsize=1)
def gl_ok() -> bool:
    """Whether MuJoCo can render headless here.

    Probed in a child process: Mesa's GL loaded into the pytest process makes a
    later torch/triton import crash (two LLVMs), and the model tests share it.
    """
    probe = "import sys; from unograsp.sources.synthetic.gl import gl_available; sys.exit(0 if gl_available() else 1)"
    try:
        return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=120).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False
