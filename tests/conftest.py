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
