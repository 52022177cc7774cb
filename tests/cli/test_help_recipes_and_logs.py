"""Smaller items of the fault review (issue 12): light help, early recipe checks, progress in logs,
a damaged prediction line, the apt lock, the package metadata and the documented cache."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from unograsp import cli

from support import drawn_bench

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"


def _python(code: str, *args: str, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env,
                          timeout=300, **kw)


LOADED_AFTER = """
import sys
from unograsp import cli
try:
    cli.main(sys.argv[1:])
except SystemExit:
    pass
print(" ".join(sorted(m for m in sys.modules if m.split(".")[0] in ("numpy", "scipy", "torch", "trl", "cv2")
                      or m.startswith("unograsp."))))
"""


def test_top_level_help_imports_no_subcommand_module():
    # `unograsp --help` lists the commands by name: no subcommand module, no numpy or scipy
    proc = _python(LOADED_AFTER, "--help")
    assert "generate" in proc.stdout and "eval" in proc.stdout
    loaded = proc.stdout.strip().splitlines()[-1].split()
    assert [m for m in loaded if m not in ("unograsp.cli", "unograsp.errors")] == []


def test_an_unknown_recipe_key_is_refused_before_torch_loads(tmp_path):
    (tmp_path / "r.yaml").write_text(f"model_name_or_path: {tmp_path}\nbench: {tmp_path}\noutput_dir: {tmp_path}/o\n"
                                     "learning_ratee: 1.0e-5\n")
    proc = _python(LOADED_AFTER, "train", "sft", "--config", str(tmp_path / "r.yaml"))
    assert "unknown recipe key 'learning_ratee'" in proc.stderr
    loaded = proc.stdout.strip().splitlines()[-1].split()
    assert "torch" not in loaded and "trl" not in loaded


@pytest.mark.parametrize("mode", ["sft", "grpo"])
def test_recipe_keys_read_from_source_are_the_trainer_fields(mode):
    pytest.importorskip("trl")
    from unograsp.train import config

    assert config.fast_trainer_fields(mode) == config.trainer_fields(mode)


def test_build_prints_progress_lines_into_a_log(tmp_path, capsys):
    # captured stderr is not a terminal: the build says how far it is, every few scenes and at the end
    drawn_bench(tmp_path, 6, (3, 5), (80, 100))
    err = capsys.readouterr().err
    assert "building 6/6 (100%)" in err and re.search(r"building \d/6 \(\d+%\)", err)


def test_progress_lines_every_n_items():
    import io

    from unograsp.progress import log_every, progress_bar

    log = io.StringIO()
    with progress_bar(100, label="scenes", stream=log) as advance:
        for _ in range(100):
            advance()
    lines = log.getvalue().splitlines()
    # one line every log_every(100) scenes, the last at 100/100
    assert len(lines) == 100 // log_every(100) and lines[-1].startswith("scenes 100/100 (100%)")


@pytest.mark.parametrize("completed, lines_wanted", [
    (0, 20),    # a fresh run: every 5 of 100
    (60, 8),    # a resumed run starts at 60/100: the 40 left give 8 lines
    (100, 0),   # nothing left: no line (the bar is already full)
])
def test_progress_of_a_resumed_run_starts_where_it_stopped(completed, lines_wanted):
    import io

    from unograsp.progress import progress_bar

    log = io.StringIO()
    with progress_bar(100, label="infer", stream=log, completed=completed) as advance:
        for _ in range(0, 100 - completed, 5):
            advance(5)  # infer advances by a batch
    lines = log.getvalue().splitlines()
    assert len(lines) == lines_wanted
    if lines:
        assert lines[0].startswith(f"infer {completed + 5}/100") and lines[-1].startswith("infer 100/100 (100%)")


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("misc-bench"), 8, (3, 6), (120, 160))


def test_resume_redoes_only_a_damaged_middle_line(bench, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    args = ["infer", "--bench", str(bench), "--setting", "som", "--split", "train", "--no-progress", "--out", str(out)]
    assert cli.main(args) == 0
    lines = out.read_bytes().splitlines(keepends=True)
    assert len(lines) >= 4
    damaged = lines[:1] + [b'{"index": 1, "model_out\n'] + lines[2:]
    out.write_bytes(b"".join(damaged))
    capsys.readouterr()
    assert cli.main(args) == 0
    assert "(1 new, 0 failed)" in capsys.readouterr().err
    again = [json.loads(x) for x in out.read_bytes().splitlines()]
    # every record once, the damaged one redone, the others untouched
    assert sorted(r["index"] for r in again) == list(range(len(lines)))
    assert {json.dumps(r, sort_keys=True) for r in again} == {json.dumps(json.loads(x), sort_keys=True) for x in lines}


def test_setup_waits_for_the_apt_lock(tmp_path):
    # a fake apt-get that fails twice (as when another apt holds the lock), then succeeds
    fake = tmp_path / "apt-get"
    fake.write_text('#!/bin/sh\nn=$(cat "$0.count" 2>/dev/null || echo 0); echo $((n + 1)) > "$0.count"\n'
                    '[ "$n" -ge 2 ]\n')
    fake.chmod(0o755)
    script = f'. "{ROOT / "scripts" / "apt_wait.sh"}"; APT_RETRY_SLEEP=0; apt_retry "{fake}" update'
    proc = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and (tmp_path / "apt-get.count").read_text().strip() == "3"
    assert proc.stderr.count("retrying") == 2
    # and the set-up uses it for both apt-get calls
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    assert "apt_wait.sh" in setup and setup.count("apt_retry apt-get") == 2


def test_package_metadata_and_docs_agree():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    # the SPDX string form (setuptools >= 77 reads it without a deprecation warning)
    assert meta["project"]["license"] == "Apache-2.0"
    assert any(r.startswith("setuptools>=") and int(r.split(">=")[1].split(".")[0]) >= 77
               for r in meta["build-system"]["requires"])
    pins = {"pyproject": meta["project"]["optional-dependencies"]["deepspeed"][0]}
    for doc in ("README.md", "docs/TRAINING.md"):
        pins[doc] = re.search(r'"(deepspeed[^"]*)"', (ROOT / doc).read_text()).group(1)
    assert len(set(pins.values())) == 1, pins
    readme = (ROOT / "README.md").read_text()
    assert "~/.cache/unograsp" in readme and "UNOGRASP_CACHE" in readme


def test_a_minimal_recipe_on_a_cpu_builds_its_trainer_config(tmp_path):
    # TRL turns bf16 on when a recipe leaves it out, and transformers then refuses a machine without a GPU
    torch = pytest.importorskip("torch")
    pytest.importorskip("trl")
    if torch.cuda.is_available():
        pytest.skip("the CPU fallback is what is tested")
    from unograsp.train import config, runner

    cfg = config.resolve("sft", {"model_name_or_path": str(tmp_path), "bench": str(tmp_path),
                                 "output_dir": str(tmp_path / "o")})
    assert runner.trainer_args("sft", cfg).bf16 is False


def test_plan_gives_no_plan_when_the_reasoner_gives_no_answer(tmp_path, capsys):
    # a reasoner that fails is not "unobstructed: grasp it now": no JSON, one line, exit 1
    import cv2
    import numpy as np

    from unograsp.reasoners import register
    from unograsp.reasoners.base import BaseReasoner
    from unograsp.reasoners.failures import FailedOutput
    from unograsp.testing.drawn import Shape, view_from_shapes

    @register("test-failing")
    class Failing(BaseReasoner):
        name = "test-failing"

        def reason(self, requests):
            return [FailedOutput("the model server is down") for _ in requests]

    view = view_from_shapes((40, 60), [Shape(1, (5, 5, 30, 30), depth=0.9), Shape(2, (20, 10, 50, 35), depth=0.85)])
    cv2.imwrite(str(tmp_path / "rgb.png"), view.rgb[:, :, ::-1])
    cv2.imwrite(str(tmp_path / "depth.png"), np.round(view.depth * 1000).astype(np.uint16))
    np.save(tmp_path / "masks.npy", view.instance_map)
    code = cli.main(["plan", "--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "depth.png"),
                     "--masks", str(tmp_path / "masks.npy"), "--target", "1", "--reasoner", "test-failing"])
    out = capsys.readouterr()
    assert code == 1 and out.out == "" and "the model server is down" in out.err
    assert len(out.err.strip().splitlines()) == 1


@pytest.mark.skipif(not __import__("support").gl_ok(), reason="no headless OpenGL for MuJoCo here")
def test_generate_prints_progress_lines_into_a_log(tmp_path):
    # stderr to a pipe (a log file): a line per scene here (two scenes), the last at 2/2
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "unograsp.cli", "generate", "--out", str(tmp_path / "s"),
                           "--scenes", "2", "--size", "64x64", "--objects", "2-3", "--views", "top",
                           "--assets", "primitives"], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "scenes 1/2 (50%)" in proc.stderr and "scenes 2/2 (100%)" in proc.stderr
