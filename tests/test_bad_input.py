"""Bad input on every command: one line on stderr and exit 2 (or the stated code), never a traceback.

One row per case (issue 12). Every case runs `unograsp` in a subprocess, as
a user would: the generator cases would load GL otherwise, and the same
table measures another checkout (`python tests/test_bad_input.py --src
OTHER/src` prints each case's exit code, to compare before and after a
change). Cases that must be refused before any work also check that the
output they name was not created.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"


@dataclass(frozen=True)
class Case:
    """One bad input: ``argv`` with ``{d}`` for the fixture folder, the exit code it must give."""

    name: str
    argv: tuple[str, ...]
    code: int = 2
    env: dict = field(default_factory=dict)
    absent: str | None = None     # a path (with {d}) that must not exist afterwards: refused before work
    stdout_has: str | None = None  # text the output must contain (help cases)
    err_has: str | None = None     # text the error line must contain (it says what is wrong)
    one_line: bool = True          # stderr is exactly one line


BENCH = ("--bench", "{d}/bench", "--setting", "som", "--no-progress")
PLAN = ("plan", "--rgb", "{d}/plan/rgb.png", "--masks", "{d}/plan/masks.npy", "--target", "1")
TINY_GEN = ("--scenes", "1", "--size", "64x64", "--objects", "2-3", "--views", "top", "--quiet")
NO_KEYS = {"OPENAI_API_KEY": None, "GEMINI_API_KEY": None, "GOOGLE_API_KEY": None, "NOPE_KEY": None}
UNREACHABLE = "http://unograsp-test.invalid"  # .invalid never resolves: no request leaves the machine

CASES = [
    # --- item 1: plan must not answer from depth that cannot support an answer
    Case("plan all-NaN depth .npy", (*PLAN, "--depth", "{d}/plan/nan.npy")),
    Case("plan --depth-scale 0", (*PLAN, "--depth", "{d}/plan/depth.png", "--depth-scale", "0")),
    Case("plan --depth-scale -1", (*PLAN, "--depth", "{d}/plan/depth.png", "--depth-scale", "-1")),
    Case("plan 8-bit depth PNG", (*PLAN, "--depth", "{d}/plan/depth8.png")),
    Case("plan no valid depth over the target", (*PLAN, "--depth", "{d}/plan/hole.npy")),
    Case("plan no valid depth around the target", (*PLAN, "--depth", "{d}/plan/ring.npy")),
    Case("plan a millimetre PNG read as metres", (*PLAN, "--depth", "{d}/plan/depth.png", "--depth-scale", "1")),
    Case("plan --reasoner oracle (needs a bench)", (*PLAN, "--depth", "{d}/plan/depth.png", "--reasoner", "oracle")),
    # --- item 11: a folder where a file is expected says so (not "no such file")
    Case("plan --rgb is a folder", ("plan", "--rgb", "{d}/plan", "--depth", "{d}/plan/depth.png",
                                    "--masks", "{d}/plan/masks.npy", "--target", "1"), err_has="is a folder"),
    Case("plan --names is a folder", (*PLAN, "--depth", "{d}/plan/depth.png", "--names", "{d}/plan"),
         err_has="is a folder"),
    Case("build --scenes is a file", ("build", "--scenes", "{d}/afile", "--out", "{d}/new-bench"),
         err_has="is a file"),
    Case("infer --bench is a file", ("infer", "--bench", "{d}/afile", "--setting", "som", "--out", "{d}/p-b.jsonl"),
         err_has="is a file"),
    # --- item 3: a Ray address nobody answers on is refused within seconds, naming it
    Case("generate --ray-address 127.0.0.1:1", ("generate", "--out", "{d}/g-ray", *TINY_GEN, "--backend", "ray",
                                                "--ray-address", "127.0.0.1:1"), absent="{d}/g-ray"),
    # --- item 7: wrong-kind or unwritable outputs
    Case("generate --out under a file", ("generate", "--out", "{d}/afile/scenes", *TINY_GEN)),
    Case("generate --out unwritable", ("generate", "--out", "/proc/unograsp-test/scenes", *TINY_GEN)),
    Case("generate unwritable UNOGRASP_CACHE", ("generate", "--out", "{d}/g-cache", *TINY_GEN),
         env={"UNOGRASP_CACHE": "/proc/unograsp-test/cache"}, absent="{d}/g-cache"),
    Case("build --out under a file", ("build", "--scenes", "{d}/scenes", "--out", "{d}/afile/bench")),
    Case("build --out unwritable", ("build", "--scenes", "{d}/scenes", "--out", "/proc/unograsp-test/bench")),
    Case("visualize --out under a file", ("visualize", "--scenes", "{d}/scenes", "--out", "{d}/afile/png")),
    Case("demo --out is a file", ("demo", "--out", "{d}/afile", "--scenes", "3")),
    Case("demo --out under a file", ("demo", "--out", "{d}/afile/demo", "--scenes", "3")),
    Case("infer --out is a folder", ("infer", *BENCH, "--out", "{d}/bench")),
    Case("infer --out under a file", ("infer", *BENCH, "--out", "{d}/afile/p.jsonl")),
    Case("infer --cache under a file", ("infer", *BENCH, "--out", "{d}/p-cache1.jsonl", "--reasoner", "openai",
                                        "--model", "m", "--cache", "{d}/afile/c.sqlite")),
    Case("infer --cache unwritable", ("infer", *BENCH, "--out", "{d}/p-cache2.jsonl", "--reasoner", "openai",
                                      "--model", "m", "--cache", "/proc/unograsp-test/c.sqlite")),
    Case("infer --cache not a database", ("infer", *BENCH, "--out", "{d}/p-cache3.jsonl", "--reasoner", "openai",
                                          "--model", "m", "--cache", "{d}/garbage.sqlite")),
    Case("infer bench records with a non-UTF-8 line", ("infer", "--bench", "{d}/bench-latin1", "--setting", "som",
                                                       "--no-progress", "--out", "{d}/p-latin1.jsonl")),
    Case("infer --reasoner oracle, GT image_id not an int", ("infer", "--bench", "{d}/bench-badgt", "--setting",
                                                             "som", "--no-progress", "--reasoner", "oracle",
                                                             "--out", "{d}/p-badgt.jsonl")),
    Case("train --model_name_or_path missing folder", ("train", "sft", "--config", "{d}/min.yaml",
                                                       "--model_name_or_path", "{d}/no-model")),
    Case("train --output_dir under a file", ("train", "sft", "--config", "{d}/min.yaml",
                                             "--output_dir", "{d}/afile/run")),
    Case("train non-UTF-8 recipe", ("train", "sft", "--config", "{d}/latin1.yaml")),
    # --- item 8: every option checked before any work
    Case("infer --style fancy", ("infer", *BENCH, "--out", "{d}/p-style.jsonl", "--style", "fancy"),
         absent="{d}/p-style.jsonl"),
    Case("infer --retries -1", ("infer", *BENCH, "--out", "{d}/p-retries.jsonl", "--reasoner", "openai",
                                "--model", "m", "--base-url", "http://127.0.0.1:1/v1", "--retries", "-1"),
         absent="{d}/p-retries.jsonl"),
    Case("infer --limit -1", ("infer", *BENCH, "--out", "{d}/p-limit.jsonl", "--limit", "-1"),
         absent="{d}/p-limit.jsonl"),
    Case("demo --split nope", ("demo", "--out", "{d}/demo-split", "--split", "nope", "--scenes", "3",
                               "--objects", "2-3", "--assets", "primitives"), absent="{d}/demo-split"),
    Case("demo --workers 0", ("demo", "--out", "{d}/demo-workers", "--workers", "0", "--scenes", "3"),
         absent="{d}/demo-workers"),
    Case("build --hf-export without datasets", ("build", "--scenes", "{d}/scenes", "--out", "{d}/bench-hf",
                                                "--hf-export"),
         env={"PYTHONPATH": "{d}/no-datasets"}, absent="{d}/bench-hf"),
    # --- item 4: missing credentials before any work (the .invalid host is never contacted)
    Case("infer gemini without a key", ("infer", *BENCH, "--out", "{d}/p-gem.jsonl", "--reasoner", "gemini",
                                        "--base-url", UNREACHABLE, "--limit", "1", "--set", "base_delay=0.01"),
         env=NO_KEYS, absent="{d}/p-gem.jsonl"),
    Case("infer openai remote without a key", ("infer", *BENCH, "--out", "{d}/p-oai.jsonl", "--reasoner", "openai",
                                               "--model", "m", "--base-url", UNREACHABLE + "/v1", "--limit", "1",
                                               "--set", "base_delay=0.01"), env=NO_KEYS, absent="{d}/p-oai.jsonl"),
    Case("infer --api-key-env names an unset variable", ("infer", *BENCH, "--out", "{d}/p-env.jsonl", "--reasoner",
                                                         "openai", "--model", "m", "--api-key-env", "NOPE_KEY",
                                                         "--limit", "1", "--set", "base_delay=0.01"),
         env=NO_KEYS, absent="{d}/p-env.jsonl"),
    # --- item 9: train help without and with a recipe; an unknown key (found before torch loads)
    Case("train sft --help", ("train", "sft", "--help"), code=0, stdout_has="model_name_or_path", one_line=False),
    Case("train grpo --help", ("train", "grpo", "--help"), code=0, stdout_has="reward_protocol", one_line=False),
    Case("train sft --config --help", ("train", "sft", "--config", "sft_tiny.yaml", "--help"), code=0,
         stdout_has="values in sft_tiny.yaml", one_line=False),
    Case("train unknown recipe key", ("train", "sft", "--config", "{d}/typo.yaml")),
]


# ------------------------------------------------------------------ fixtures

def make_fixtures(d: Path) -> Path:
    """Everything the cases point at, under ``d``: a bench, scenes, plan files, broken copies."""
    import cv2

    sys.path.insert(0, str(TESTS))
    from support import drawn_bench

    from unograsp.testing.drawn import Shape, view_from_shapes

    d.mkdir(parents=True, exist_ok=True)
    bench = drawn_bench(d, 6, (3, 6), (120, 160))
    (d / "afile").write_text("a file, not a folder\n")
    (d / "garbage.sqlite").write_bytes(b"this is not an sqlite database, only some text" * 40)
    # plan inputs: a box (3) lies on the left can (1)
    view = view_from_shapes((60, 100), [
        Shape(1, (5, 10, 40, 50), kind="ellipse", depth=0.9, colour="red", category="can"),
        Shape(2, (60, 10, 95, 50), kind="ellipse", depth=0.9, colour="red", category="can"),
        Shape(3, (25, 5, 50, 30), depth=0.85, colour="blue", category="box"),
    ])
    p = d / "plan"
    p.mkdir(exist_ok=True)
    cv2.imwrite(str(p / "rgb.png"), view.rgb[:, :, ::-1])
    cv2.imwrite(str(p / "depth.png"), np.round(view.depth * 1000).astype(np.uint16))
    cv2.imwrite(str(p / "depth8.png"), np.clip(view.depth * 255, 0, 255).astype(np.uint8))
    np.save(p / "masks.npy", view.instance_map)
    np.save(p / "nan.npy", np.full(view.depth.shape, np.nan, np.float32))
    np.save(p / "hole.npy", np.where(view.instance_map == 1, 0, view.depth).astype(np.float32))
    np.save(p / "ring.npy", np.where(view.instance_map == 1, view.depth, np.nan).astype(np.float32))
    # a bench whose SoM records hold a Latin-1 line, and one whose GT has a wrong-typed image_id
    latin = d / "bench-latin1"
    shutil.copytree(bench, latin)
    recs = (latin / "test_som.jsonl").read_bytes().splitlines(keepends=True)
    (latin / "test_som.jsonl").write_bytes(b"".join(recs[:1] + [recs[1].replace(b"object", b"obj\xe9t")] + recs[2:]))
    badgt = d / "bench-badgt"
    shutil.copytree(bench, badgt)
    gt = json.loads((badgt / "test_GT.json").read_text())
    gt[0]["image_id"] = "ten"
    (badgt / "test_GT.json").write_text(json.dumps(gt))
    # recipes
    (d / "min.yaml").write_text(f"model_name_or_path: {d / 'bench'}\nbench: {bench}\noutput_dir: {d / 'run'}\n")
    (d / "typo.yaml").write_text(f"model_name_or_path: {d / 'bench'}\nbench: {bench}\noutput_dir: {d / 'run'}\n"
                                 "learning_ratee: 1.0e-5\n")
    (d / "latin1.yaml").write_bytes(b"model_name_or_path: caf\xe9\nbench: b\noutput_dir: o\n")
    # a `datasets` that cannot be imported, first on the path
    nd = d / "no-datasets" / "datasets"
    nd.mkdir(parents=True, exist_ok=True)
    (nd / "__init__.py").write_text("raise ImportError('datasets is blocked for this test')\n")
    return d


def run_case(case: Case, d: Path, src: Path = SRC, timeout: float = 120.0) -> dict:
    """Run one case; its exit code ("timeout" past ``timeout``), stdout, stderr and seconds."""
    env = dict(os.environ, OMP_NUM_THREADS="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    paths = [str(src)]
    for key, value in case.env.items():
        if value is None:
            env.pop(key, None)
        elif key == "PYTHONPATH":
            paths.insert(0, value.format(d=d))
        else:
            env[key] = value.format(d=d)
    env["PYTHONPATH"] = os.pathsep.join(paths)
    argv = [a.format(d=d) for a in case.argv]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True,
                              env=env, timeout=timeout, cwd=d, start_new_session=True)
        code, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        def text(b):
            return b.decode(errors="replace") if isinstance(b, bytes) else (b or "")

        code, out, err = "timeout", text(exc.stdout), text(exc.stderr)
    return {"code": code, "stdout": out, "stderr": err, "seconds": time.perf_counter() - t0}


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    return make_fixtures(tmp_path_factory.mktemp("bad-input"))


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_its_exit_code(fixtures, case):
    got = run_case(case, fixtures, timeout=60)
    err = got["stderr"]
    assert "Traceback" not in err, err
    assert got["code"] == case.code, err
    lines = [line for line in err.splitlines() if line.strip()]
    if case.one_line:
        # exactly one line, the CLI's error line naming the command
        assert len(lines) == 1 and lines[0].startswith(f"unograsp {case.argv[0]}: error: "), err
    if case.stdout_has:
        assert case.stdout_has in got["stdout"]
    if case.err_has:
        assert case.err_has in err, err
    if case.absent:
        assert not Path(case.absent.format(d=fixtures)).exists(), "refused only after it started work"


def _table(src: Path, d: Path, timeout: float) -> None:
    """Print ``name | exit code | seconds | last stderr line`` per case for the checkout at ``src``."""
    print("| case | exit | s | stderr (last line) |\n|---|---|---|---|")
    for case in CASES:
        got = run_case(case, d, src=src, timeout=timeout)
        tb = " (traceback)" if "Traceback" in got["stderr"] else ""
        last = (got["stderr"].strip().splitlines() or [""])[-1][:90].replace("|", "/")
        print(f"| {case.name} | {got['code']}{tb} | {got['seconds']:.1f} | {last} |", flush=True)


if __name__ == "__main__":
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description="exit code of every bad-input case for one checkout")
    ap.add_argument("--src", type=Path, default=SRC, help="the src/ folder of the checkout to measure")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds before a case counts as hanging")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        _table(a.src, make_fixtures(Path(tmp)), a.timeout)
