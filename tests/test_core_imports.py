"""The core stays light: importing it never pulls in torch, MuJoCo, Ray or a model client."""

import subprocess
import sys

CORE = ["unograsp", "unograsp.scene", "unograsp.obstruction", "unograsp.query", "unograsp.traces",
        "unograsp.evaluation.metrics", "unograsp.evaluation.evaluate", "unograsp.cli"]
HEAVY = ["torch", "mujoco", "ray", "transformers", "vllm", "openai", "google.genai", "datasets"]


def test_core_imports_no_heavy_backend():
    code = (
        "import importlib, sys\n"
        f"for m in {CORE!r}: importlib.import_module(m)\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
