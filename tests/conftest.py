"""Shared test set-up: one thread per library on these 2-core machines."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

# Rule: never render with MuJoCo inside the pytest process (run `unograsp` in a
# subprocess instead). Mesa's llvmpipe loads its own LLVM; importing torch's
# triton after it segfaults the whole run. Importing triton first (when torch
# is installed) keeps an accidental in-process render from taking the suite down.
try:
    import triton  # noqa: F401
except ImportError:
    pass


# ------------------------------------------------------------------ markers
# The folders whose every test runs MuJoCo, a model or a training step in a child
# process take seconds each: they are `slow`, so that `pytest -m "not slow"` is the
# inner loop (under a minute) while CI runs everything (`pytest` with no selection).
_SLOW_FOLDERS = ("sim", "robot", "train")


def _cuda_available() -> bool:
    try:
        import torch
    except ImportError:
        return False
    return bool(torch.cuda.is_available())


def pytest_collection_modifyitems(config, items):
    import pathlib

    import pytest

    tests = pathlib.Path(__file__).resolve().parent
    gpu_skip = None
    for item in items:
        folder = pathlib.Path(str(item.fspath)).resolve().relative_to(tests).parts[0]
        if folder in _SLOW_FOLDERS:
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("gpu") is not None:
            if gpu_skip is None:  # torch is imported only when a gpu test is collected
                gpu_skip = pytest.mark.skip(reason="needs a CUDA GPU") if not _cuda_available() else False
            if gpu_skip:
                item.add_marker(gpu_skip)
