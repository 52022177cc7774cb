"""Bad input on every command: one line on stderr and exit 2 (or the stated code), never a traceback.

One row per case (issue 12). Every case runs `unograsp` in a subprocess, as
a user would: the generator cases would load GL otherwise, and the same
table measures another checkout (`python tests/cli/test_bad_input.py --src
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

TESTS = Path(__file__).resolve().parents[1]  # tests/, where support.py lives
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
    unchanged: str | None = None   # a file (with {d}) whose bytes must be the same afterwards: an input kept whole
    fsize: int | None = None       # bytes a file may grow to (RLIMIT_FSIZE): a full disk, without filling one


BENCH = ("--bench", "{d}/bench", "--setting", "som", "--no-progress")
PLAN = ("plan", "--rgb", "{d}/plan/rgb.png", "--masks", "{d}/plan/masks.npy", "--target", "1")
TINY_GEN = ("--scenes", "1", "--size", "64x64", "--objects", "2-3", "--views", "top", "--quiet")
NO_KEYS = {"OPENAI_API_KEY": None, "GEMINI_API_KEY": None, "GOOGLE_API_KEY": None, "NOPE_KEY": None}
UNREACHABLE = "http://unograsp-test.invalid"  # .invalid never resolves: no request leaves the machine

ROBOT = ("--reasoner", "oracle", "--quiet", "--no-images")
# Hostile learned-model files, each with its hash recomputed (anyone can): name, what is wrong, text of the error.
MODEL_CASES = [
    ("depth-huge", "trees.depth 10**9 (a walk of a billion steps)", "trees.depth"),
    ("depth-short", "trees.depth 1 for trees 5 deep (answers from inner nodes)", "deep"),
    ("threshold-nan", "a NaN threshold", "trees.threshold"),
    ("rate-inf", "rate Infinity", "trees.rate"),
    ("cal-nan", "a NaN in the edge calibration", "edge_calibration."),
    ("cal-falls", "an answer calibration that falls", "must rise"),
    ("other-7", "other_probability 7", "other_probability"),
    ("ask-nan", "ask_below NaN", "ask_below"),
    ("ask-bool", "ask_below true", "ask_below"),
    ("feature-999", "a feature index of 999", "trees.feature"),
    ("feature-neg", "a feature index of -7 (read as feature 0 before)", "trees.feature"),
    ("cycle", "a tree whose first node is its own child", "child"),
    ("big", "a 65 MB file (refused before it is read)", "larger than a model file"),
]

# Broken robot suites (made by make_fixtures from one good suite): file name, what is wrong, text of the error.
SUITE_CASES = [
    ("target-999", "target 999 is no object", "target 999"),
    ("target-0", "target 0 (the bin)", "target 0"),
    ("target-str", "target a string", "not an object id"),
    ("target-none", "no target", "not an object id"),
    ("num-neg", "negative num_objects", "num_objects"),
    ("kmax-neg", "negative k_max", "k_max"),
    ("dup-id", "a scenario id twice", "twice"),
    ("huge-pose", "an object at 1e30 m", "impossible pose"),
    ("nan-pose", "an object at NaN", "impossible pose"),
    ("no-objects", "a scene of zero objects", "no objects"),
    ("pose-str", "an object's position a string (the one scene.json reader names the row)",
     "objects[0]: position is not 3 of numbers"),
    ("files-up", "a view's file list leads out of the scene folder (now refused by the suite check itself)", "leads outside"),
    ("not-ready", "scenes not made --robot-ready", "--robot-ready"),
    ("camera", "an unknown camera", "camera"),
    ("scenarios-str", "scenarios a string", "not a robot suite"),
    ("scenarios-ints", "scenarios a list of numbers", "not a robot suite"),
    ("deep", "'[' x 100000", "not a robot suite"),
    # an asset is a name in the installed index, never a path (a KeyError traceback before)
    ("asset-unknown", "an object's asset names a path outside", "is not installed here"),
]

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
    # === issue 17 ===
    # --- item 1: paths read from inputs stay inside their folder, refused before any work naming the record
    Case("infer record image ../../../../etc/passwd", ("infer", "--bench", "{d}/bench-up", "--setting", "som",
                                                       "--no-progress", "--out", "{d}/p-up.jsonl"),
         err_has="record 2", absent="{d}/p-up.jsonl"),
    Case("infer record image an absolute path", ("infer", "--bench", "{d}/bench-abs", "--setting", "som",
                                                 "--no-progress", "--out", "{d}/p-abs.jsonl"),
         err_has="absolute", absent="{d}/p-abs.jsonl"),
    Case("infer --icl example image ../../../../etc/passwd", ("infer", "--bench", "{d}/bench-icl-up", "--setting",
                                                              "som", "--no-progress", "--reasoner", "openai",
                                                              "--model", "m", "--base-url", UNREACHABLE + "/v1",
                                                              "--api-key-env", "DUMMY_KEY", "--icl",
                                                              "--out", "{d}/p-icl-up.jsonl"),
         env={"DUMMY_KEY": "not-a-key"}, err_has="leads outside", absent="{d}/p-icl-up.jsonl"),
    Case("build scene.json files.rgb ../../secret", ("build", "--scenes", "{d}/scenes-up", "--out", "{d}/bench-up2"),
         err_has="files.rgb", absent="{d}/bench-up2"),
    Case("robot run scene ../ outside the scenes", ("robot", "run", "--suite", "{d}/suites/scene-up.json",
                                                    *ROBOT, "--out", "{d}/r-scene-up"), absent="{d}/r-scene-up"),
    Case("report --robot episode names a path", ("report", "--bench", "{d}/bench", "--pred", "{d}/p-som.jsonl",
                                                 "--out", "{d}/rep-up", "--robot", "{d}/r-badeps"),
         err_has="episodes.jsonl"),
    # --- item 2: ids become file names only when they can be one
    Case("robot run id ../../../../ESCAPED", ("robot", "run", "--suite", "{d}/suites/id-up.json", *ROBOT,
                                              "--out", "{d}/r-id-up/o"), err_has="cannot be a file name",
         absent="{d}/r-id-up"),
    Case("robot run id with ':'", ("robot", "run", "--suite", "{d}/suites/id-colon.json", *ROBOT,
                                   "--out", "{d}/r-id-colon"), absent="{d}/r-id-colon"),
    Case("robot run id with a newline", ("robot", "run", "--suite", "{d}/suites/id-nl.json", *ROBOT,
                                         "--out", "{d}/r-id-nl"), err_has="control", absent="{d}/r-id-nl"),
    # --- item 4: a resume whose results would depend on other inputs or settings is refused, naming them
    Case("infer resume with another --style", ("infer", *BENCH, "--out", "{d}/p-resume.jsonl", "--style",
                                               "ratio_point"), err_has="reasoner_settings"),
    Case("infer resume on edited bench records", ("infer", "--bench", "{d}/bench-edit", "--setting", "som",
                                                  "--no-progress", "--out", "{d}/p-edit.jsonl"), err_has="bench_files"),
    Case("infer resume after an instance map was replaced", ("infer", "--bench", "{d}/bench-img", "--setting",
                                                             "som", "--no-progress", "--out", "{d}/p-img.jsonl"),
         err_has="per-image files"),
    Case("infer resume with a corrupt PRED.config.json", ("infer", *BENCH, "--out", "{d}/p-badcfg.jsonl"),
         err_has="--restart"),
    Case("robot run resume with another --seed", ("robot", "run", "--suite", "{d}/suites/done.json", *ROBOT,
                                                  "--limit", "1", "--seed", "3", "--out", "{d}/r-done"),
         err_has="seed"),
    Case("robot run resume with another --reasoner", ("robot", "run", "--suite", "{d}/suites/done.json",
                                                      "--reasoner", "geometric", "--quiet", "--no-images",
                                                      "--limit", "1", "--out", "{d}/r-done"), err_has="reasoners"),
    Case("robot run resume with another --set", ("robot", "run", "--suite", "{d}/suites/done.json", *ROBOT,
                                                 "--limit", "1", "--set", "min_ratio=0.99", "--out", "{d}/r-done"),
         err_has="set"),
    Case("robot run resume after the suite was edited", ("robot", "run", "--suite", "{d}/suites/edited.json", *ROBOT,
                                                         "--limit", "1", "--out", "{d}/r-edited"), err_has="suite"),
    Case("robot run resume after a scene.json was edited", ("robot", "run", "--suite", "{d}/suites/done-b.json",
                                                            *ROBOT, "--limit", "1", "--out", "{d}/r-done-scene"),
         err_has="scenes."),
    Case("robot run corrupt run_config.json", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT,
                                               "--out", "{d}/r-badcfg"), err_has="run_config.json"),
    Case("generate --start 2 with another seed into a folder of scenes 0-1",
         ("generate", "--out", "{d}/g-made", "--start", "2", *TINY_GEN, "--seed", "7"), err_has="seed",
         absent="{d}/g-made/scene_000002"),
    # --- item 5: suites checked against their scenes before any work
    *[Case(f"robot run suite: {why}", ("robot", "run", "--suite", f"{{d}}/suites/{name}.json", *ROBOT,
                                       "--out", f"{{d}}/r-{name}"), err_has=has, absent=f"{{d}}/r-{name}")
      for name, why, has in SUITE_CASES],
    # --- item 9: sizes: a decompression bomb is refused from its header, views and targets too small to judge
    Case("plan --rgb a PNG declaring 20000x20000", ("plan", "--rgb", "{d}/plan/bomb.png", "--depth",
                                                   "{d}/plan/depth.png", "--masks", "{d}/plan/masks.npy",
                                                   "--target", "1"), err_has="declares 20000x20000"),
    Case("plan --masks a .npy declaring 20000x20000", (*PLAN[:4], "{d}/plan/bomb.npy", "--target", "1",
                                                       "--depth", "{d}/plan/depth.png"),
         err_has="declares 20000x20000"),
    Case("plan a 1x1 view", ("plan", "--rgb", "{d}/plan/one.png", "--depth", "{d}/plan/one.npy", "--masks",
                             "{d}/plan/one-masks.npy", "--target", "1"), err_has="too small"),
    Case("plan a target of 3 visible pixels", (*PLAN[:4], "{d}/plan/speck.npy", "--target", "1",
                                               "--depth", "{d}/plan/depth.png"), err_has="too few"),
    # --- item 10: wrong-typed inputs, unwritable outputs, deep nesting, NaN: one line, never a traceback
    Case("robot run --out is a file", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT, "--out", "{d}/afile")),
    Case("robot run --out unwritable", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT,
                                        "--out", "/proc/unograsp-test/run")),
    Case("robot scenarios --out under a file", ("robot", "scenarios", "--scenes", "{d}/rscenes",
                                                "--out", "{d}/afile/suite.json")),
    Case("report --robot corrupt results.json", ("report", "--bench", "{d}/bench", "--pred", "{d}/p-som.jsonl",
                                                 "--out", "{d}/rep-badres", "--robot", "{d}/r-badres"),
         err_has="results.json"),
    Case("eval GT '[' x 100000", ("eval", "--gt", "{d}/deep.json", "--pred", "{d}/p-som.jsonl", "--setting", "som")),
    Case("eval predictions '[' x 100000", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/deep.json",
                                           "--setting", "som")),
    Case("build --split nan:1:1", ("build", "--scenes", "{d}/scenes", "--out", "{d}/bench-nan", "--split", "nan:1:1"),
         absent="{d}/bench-nan"),
    Case("build --split inf:1:1", ("build", "--scenes", "{d}/scenes", "--out", "{d}/bench-inf", "--split", "inf:1:1"),
         absent="{d}/bench-inf"),
    # === issue 24 ===
    # --- item 1: an output that is an input (or inside one, or holding one) is refused before any work
    Case("eval --json equal to --pred", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/p-som.jsonl",
                                         "--json", "{d}/p-som.jsonl"), err_has="--pred", unchanged="{d}/p-som.jsonl"),
    Case("eval --per-query equal to --gt", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/p-som.jsonl",
                                            "--per-query", "{d}/bench/test_GT.json"), err_has="--gt",
         unchanged="{d}/bench/test_GT.json"),
    # a symbolic link to the predictions is the predictions
    Case("eval --json a link to --pred", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/p-som.jsonl",
                                          "--json", "{d}/p-som-link.jsonl"), err_has="--pred",
         unchanged="{d}/p-som.jsonl"),
    # two outputs in one file: one would replace the other
    Case("eval --json equal to --per-query", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/p-som.jsonl",
                                              "--json", "{d}/same.json", "--per-query", "{d}/same.json"),
         absent="{d}/same.json"),
    Case("plan --image equal to --rgb", (*PLAN, "--depth", "{d}/plan/depth.png", "--image", "{d}/plan/rgb.png"),
         err_has="--rgb", unchanged="{d}/plan/rgb.png"),
    # a suite written over a scene's metadata, inside --scenes
    Case("robot scenarios --out a scene.json inside --scenes",
         ("robot", "scenarios", "--scenes", "{d}/rscenes", "--out", "{d}/rscenes/scene_000000/scene.json",
          "--no-physics"), err_has="inside --scenes", unchanged="{d}/rscenes/scene_000000/scene.json"),
    Case("train sft --output_dir inside the bench", ("train", "sft", "--config", "{d}/min.yaml",
                                                     "--output_dir", "{d}/bench/run"), err_has="inside --bench",
         absent="{d}/bench/run"),
    Case("train learned --out the bench's GT", ("train", "learned", "--bench", "{d}/bench",
                                                "--out", "{d}/bench/test_GT.json"), err_has="--bench",
         unchanged="{d}/bench/test_GT.json"),
    Case("infer --out the bench's own records", ("infer", *BENCH, "--out", "{d}/bench/test_som.jsonl"),
         err_has="inside --bench", unchanged="{d}/bench/test_som.jsonl"),
    # an earlier report folder is emptied first: predictions kept in it would go with it
    Case("report --out a folder holding --pred", ("report", "--bench", "{d}/bench", "--pred", "{d}/rep-old/p.jsonl",
                                                  "--out", "{d}/rep-old"), err_has="holds --pred",
         unchanged="{d}/rep-old/p.jsonl"),
    Case("build --out equal to --scenes", ("build", "--scenes", "{d}/scenes", "--out", "{d}/scenes"),
         err_has="--scenes", unchanged="{d}/scenes/s0/scene.json"),
    Case("visualize --out inside --scenes", ("visualize", "--scenes", "{d}/rscenes", "--out",
                                             "{d}/rscenes/scene_000000"), err_has="inside --scenes",
         unchanged="{d}/rscenes/scene_000000/scene.json"),
    Case("robot run --out equal to the suite's scenes", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT,
                                                         "--out", "{d}/rscenes"), err_has="scenes",
         unchanged="{d}/rscenes/scene_000000/scene.json"),
    Case("robot run --record equal to --out", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT,
                                               "--out", "{d}/r-rec-same", "--record", "{d}/r-rec-same"),
         err_has="--record", absent="{d}/r-rec-same"),
    Case("generate --out the asset cache", ("generate", "--out", "{d}/g-in-cache", *TINY_GEN),
         env={"UNOGRASP_CACHE": "{d}/g-in-cache"}, err_has="asset cache", absent="{d}/g-in-cache"),
    # --- item 3: a full disk while writing a model leaves the earlier model file whole, and says so
    Case("train learned --out an existing model on a full disk",
         ("train", "learned", "--bench", "{d}/bench", "--out", "{d}/model-old.json", "--trees", "5", "--quiet"),
         code=1, fsize=1024, err_has="unchanged", unchanged="{d}/model-old.json"),
    # --- item 2: a resume checks the content of what it reuses, not only names and sizes
    Case("infer resume after an instance map was rewritten at the same size",
         ("infer", "--bench", "{d}/bench-same", "--setting", "som", "--no-progress", "--out", "{d}/p-same.jsonl"),
         err_has="has other content", unchanged="{d}/p-same.jsonl"),
    # the learned model file replaced at the same path: other answers, so another run
    Case("robot run resume after the --model file was replaced",
         ("robot", "run", "--suite", "{d}/suites/ok.json", "--reasoner", "learned", "--model", "{d}/model-a.json",
          "--quiet", "--no-images", "--limit", "1", "--out", "{d}/r-model"), err_has="reasoners",
         unchanged="{d}/r-model/results.json"),
    # --- item 4: a model file is data, checked whatever its hash says
    *[Case(f"plan --reasoner learned --model: {why}", (*PLAN, "--depth", "{d}/plan/depth.png", "--reasoner", "learned",
                                                       "--model", f"{{d}}/models/{name}.json"), err_has=has)
      for name, why, has in MODEL_CASES],
    # --- item 6: confidences that are no probabilities are counted and shown, never clipped and scored
    Case("eval confidences 7.5, -2, NaN, strings; edge keys 1>1, x>y",
         ("eval", "--gt", "{d}/bench/test_GT.json", "--pred", "{d}/p-conf.jsonl", "--setting", "som"),
         code=0, one_line=False, stdout_has="not scored: 4 confidences"),
    # --- item 7: depth that cannot support an answer: refused by plan and replay, a counted failure in infer
    Case("plan a constant 0.7 m depth map", (*PLAN, "--depth", "{d}/plan/flat.npy"), err_has="no relief"),
    # every record fails (exit 1) naming why, none is answered "unobstructed"
    Case("infer a bench whose depth is constant", ("infer", "--bench", "{d}/bench-flat", "--setting", "som",
                                                   "--no-progress", "--out", "{d}/p-flat.jsonl"),
         code=1, one_line=False, err_has="no relief"),
    Case("robot run --robot replay, a 10x10 depth map in a 240x180 recording",
         ("robot", "run", "--robot", "replay", "--suite", "{d}/rec-small/suite.json", *ROBOT,
          "--out", "{d}/r-rec-small"), err_has="does not match", absent="{d}/r-rec-small"),
    Case("robot run --robot replay, an all-NaN depth map", ("robot", "run", "--robot", "replay", "--suite",
                                                            "{d}/rec-nan/suite.json", *ROBOT, "--out", "{d}/r-rec-nan"),
         err_has="no valid depth", absent="{d}/r-rec-nan"),
    # --- item 8: a damaged robot run folder is found before the report writes anything (its rerun then works)
    Case("report --robot corrupt results.json writes no half report",
         ("report", "--bench", "{d}/bench", "--pred", "{d}/p-som.jsonl", "--out", "{d}/rep-badres2",
          "--robot", "{d}/r-badres"), err_has="results.json", absent="{d}/rep-badres2"),
    # --- item 10: ids index no array: ids from 60001 and near 2**31 plan as the same view with ids 1..3 does
    *[Case(f"plan --reasoner {r} with ids from {low}", ("plan", "--rgb", "{d}/plan/rgb.png", "--depth",
                                                         "{d}/plan/depth.png", "--masks", f"{{d}}/plan/masks-{low}.npy",
                                                         "--target", str(low + 1), "--reasoner", r),
           code=0, one_line=False, stdout_has=f'"id": {low + 3}')
      for r in ("geometric", "learned") for low in (60000, 2**31 - 10)],
    # --- item 11: what gave tracebacks now gives one line
    Case("robot scenarios a scene.json of 50,000 nested lists", ("robot", "scenarios", "--scenes", "{d}/rs-deep",
                                                                  "--out", "{d}/s-deep.json", "--no-physics"),
         err_has="nested too deeply", absent="{d}/s-deep.json"),
    Case("robot scenarios junk/scene.json of {}", ("robot", "scenarios", "--scenes", "{d}/rs-junk",
                                                   "--out", "{d}/s-junk.json", "--no-physics"),
         err_has="unknown format", absent="{d}/s-junk.json"),
    Case("robot scenarios a scene file leading outside", ("robot", "scenarios", "--scenes", "{d}/rs-filesup",
                                                          "--out", "{d}/s-up.json", "--no-physics"),
         err_has="leads outside", absent="{d}/s-up.json"),
    # OSError 36 before: a name longer than any file system takes
    Case("build a 300-character file name in scene.json", ("build", "--scenes", "{d}/scenes-long",
                                                           "--out", "{d}/b-long"), err_has="longer than"),
    Case("build --split 1e308:1e308:1e308 (the sum is infinite)",
         ("build", "--scenes", "{d}/scenes", "--out", "{d}/b-huge-split", "--split", "1e308:1e308:1e308"),
         absent="{d}/b-huge-split"),
    Case("train learned --seed -1", ("train", "learned", "--bench", "{d}/bench", "--out", "{d}/m-seed.json",
                                     "--seed", "-1"), err_has="--seed", absent="{d}/m-seed.json"),
    Case("infer --set a value of 50,000 nested lists", ("infer", *BENCH, "--out", "{d}/p-set-deep.jsonl",
                                                        "--set", "min_ratio=" + "[" * 50_000),
         err_has="nested too deeply", absent="{d}/p-set-deep.jsonl"),
    Case("infer nlp a name_for_all.json of 50,000 nested objects",
         ("infer", "--bench", "{d}/bench-deepnames", "--setting", "nlp", "--no-progress",
          "--out", "{d}/p-deepnames.jsonl"), err_has="nested too deeply"),
    Case("robot run --robot replay, executions.jsonl of 50,000 nested lists",
         ("robot", "run", "--robot", "replay", "--suite", "{d}/rec-deep/suite.json", *ROBOT, "--out", "{d}/r-rec-deep"),
         err_has="not an execution", absent="{d}/r-rec-deep"),
    Case("robot run --robot replay, an outcome's disturbance_max_mm \"abc\"",
         ("robot", "run", "--robot", "replay", "--suite", "{d}/rec-abc/suite.json", *ROBOT, "--out", "{d}/r-rec-abc"),
         err_has="disturbance_max_mm", absent="{d}/r-rec-abc"),
    # one line, not libpng's own line first
    Case("robot run --robot replay, a recording's RGB cut in half",
         ("robot", "run", "--robot", "replay", "--suite", "{d}/rec-half/suite.json", *ROBOT, "--out", "{d}/r-rec-half"),
         err_has="not a whole PNG", absent="{d}/r-rec-half"),
    Case("robot run --record under a file", ("robot", "run", "--suite", "{d}/suites/ok.json", *ROBOT,
                                             "--out", "{d}/r-rec-file", "--record", "{d}/afile/rec"),
         err_has="--record", absent="{d}/r-rec-file"),
    # a recording started on a resume would lack the episodes run before
    Case("robot run --record added on resume", ("robot", "run", "--suite", "{d}/suites/done.json", *ROBOT,
                                                "--limit", "1", "--out", "{d}/r-done", "--record", "{d}/rec-late"),
         err_has="record", absent="{d}/rec-late"),
    # --- symbolic links: one leading out of the bench is refused naming the flag that trusts it
    Case("infer a bench whose images_som is a link to another folder",
         ("infer", "--bench", "{d}/bench-link", "--setting", "som", "--no-progress", "--out", "{d}/p-link.jsonl"),
         err_has="--follow-links", absent="{d}/p-link.jsonl"),
    # the user vouches for the links: it runs
    Case("infer --follow-links on a bench whose images_som is a link",
         ("infer", "--bench", "{d}/bench-link", "--setting", "som", "--no-progress", "--follow-links",
          "--out", "{d}/p-link2.jsonl"), code=0, one_line=False, err_has="5/5 queries"),
    # trusting links does not let a record's '..' out
    Case("infer --follow-links, a record image ../../../../etc/passwd",
         ("infer", "--bench", "{d}/bench-up", "--setting", "som", "--no-progress", "--follow-links",
          "--out", "{d}/p-up2.jsonl"), err_has="leads outside", absent="{d}/p-up2.jsonl"),
    # visualize reads the scene's files through scene.json: a scene with a link out is skipped, counted (exit 1)
    # and named with the flag that trusts it
    Case("visualize scenes whose rgb file is a link", ("visualize", "--scenes", "{d}/g-link", "--out", "{d}/v-link"),
         code=1, one_line=False, err_has="--follow-links"),
    Case("visualize --follow-links on scenes whose rgb file is a link",
         ("visualize", "--scenes", "{d}/g-link", "--out", "{d}/v-link2", "--n", "1", "--follow-links"),
         code=0, one_line=False),
    # a config that cannot be read is named as unreadable, not as missing
    Case("report --pred whose config is not JSON", ("report", "--bench", "{d}/bench", "--pred", "{d}/pcfg/preds.jsonl",
                                                    "--out", "{d}/rep-cfg"), err_has="preds.config.json unreadable"),
    Case("report --pred with no config and no setting in its name",
         ("report", "--bench", "{d}/bench", "--pred", "{d}/pcfg-none/preds.jsonl", "--out", "{d}/rep-cfg2"),
         err_has="no preds.config.json"),
    # --- item 11: predictions of the other setting are named, not scored 0
    Case("eval SoM predictions with --setting nlp", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred",
                                                     "{d}/p-som.jsonl", "--setting", "nlp"), err_has="--setting som"),
    Case("eval NLP predictions with --setting som", ("eval", "--gt", "{d}/bench/test_GT.json", "--pred",
                                                     "{d}/p-nlp.jsonl", "--setting", "som"), err_has="--setting nlp"),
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
    _bomb_png(p / "bomb.png", 20000, 20000)
    with (p / "bomb.npy").open("wb") as fh:  # a header declaring 400 M pixels, and no data
        np.lib.format.write_array_header_1_0(fh, {"descr": "<i4", "fortran_order": False, "shape": (20000, 20000)})
    cv2.imwrite(str(p / "one.png"), np.zeros((1, 1, 3), np.uint8))
    np.save(p / "one.npy", np.ones((1, 1), np.float32))
    np.save(p / "one-masks.npy", np.ones((1, 1), np.int32))
    speck = np.where(view.instance_map == 1, 0, view.instance_map).astype(np.int32)
    speck[30, 20:23] = 1
    np.save(p / "speck.npy", speck)
    np.save(p / "flat.npy", np.full(view.depth.shape, 0.7, np.float32))
    for low in (60000, 2**31 - 10):
        np.save(p / f"masks-{low}.npy", np.where(view.instance_map > 0, view.instance_map.astype(np.int64) + low, 0)
                .astype(np.int32))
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
    _issue17_fixtures(d, bench)
    _hostile_models(d)
    return d


def _hostile_models(d: Path) -> None:
    """One model file per MODEL_CASES row: the shipped model with one value changed and its hash recomputed."""
    from unograsp.reasoners.learned import model as M

    base = json.loads(M.DEFAULT_MODEL.read_text())
    folder = d / "models"
    folder.mkdir()

    def t(m):
        return m["trees"]

    changes = {
        "depth-huge": lambda m: t(m).update(depth=10**9),
        "depth-short": lambda m: t(m).update(depth=1),
        "threshold-nan": lambda m: t(m)["threshold"][0].__setitem__(0, float("nan")),
        "rate-inf": lambda m: t(m).update(rate=float("inf")),
        # a NaN where the calibration keeps its numbers: a breakpoint (isotonic) or the slope (platt)
        "cal-nan": lambda m: (m["edge_calibration"]["y"].__setitem__(0, float("nan"))
                              if m["edge_calibration"].get("y") else m["edge_calibration"].update(a=float("nan"))),
        "cal-falls": lambda m: m["answer_calibration"].update(y=m["answer_calibration"]["y"][::-1]),
        "other-7": lambda m: m.update(other_probability=7),
        "ask-nan": lambda m: m.update(ask_below=float("nan")),
        "ask-bool": lambda m: m.update(ask_below=True),
        "feature-999": lambda m: t(m)["feature"][0].__setitem__(0, 999),
        "feature-neg": lambda m: t(m)["feature"][0].__setitem__(0, -7),
        "cycle": lambda m: t(m)["left"][0].__setitem__(0, 0),
    }
    for name, change in changes.items():
        m = json.loads(json.dumps(base))
        change(m)
        body = {k: v for k, v in m.items() if k != "sha256"}
        (folder / f"{name}.json").write_text(json.dumps({**body, "sha256": M._digest(body)}))
    with (folder / "big.json").open("wb") as fh:  # sparse: 65 MB on paper, nothing on disk
        fh.truncate(65 << 20)


def _cli_ok(*argv: str) -> None:
    """Run ``unograsp ARGV`` in a child process (it may render) and insist that it succeeds."""
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True, env=env,
                          timeout=600)
    assert proc.returncode == 0, (argv, proc.stderr)


def _edit_json(src: Path, dst: Path, change) -> None:
    data = json.loads(src.read_text())
    change(data)
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(json.dumps(data))


def _issue17_fixtures(d: Path, bench: Path) -> None:
    """Inputs of the issue-17 cases: escaping paths and ids, runs to resume wrongly, broken suites."""
    import cv2

    from unograsp import cli

    def records_with_image(folder: str, image: str, split: str = "test") -> None:
        b = d / folder
        shutil.copytree(bench, b)
        recs = [json.loads(x) for x in (b / f"{split}_som.jsonl").read_text().splitlines()]
        for r in recs[1:]:  # the ICL examples may come from any record but the first
            r["image"] = [image]
        (b / f"{split}_som.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))

    records_with_image("bench-up", "../../../../etc/passwd")
    records_with_image("bench-abs", "/etc/passwd")
    records_with_image("bench-icl-up", "../../../../etc/passwd", split="train")
    shutil.copytree(d / "scenes", d / "scenes-up")
    first = sorted((d / "scenes-up").iterdir())[0] / "scene.json"
    _edit_json(first, first, lambda m: m["views"][0]["files"].update(rgb="../../secret/private.png"))
    # predictions of both settings, a run to resume with other settings, a run on records edited afterwards
    quiet = ("--no-progress",)
    for setting in ("som", "nlp"):
        assert cli.main(["infer", "--bench", str(bench), "--setting", setting, *quiet,
                         "--out", str(d / f"p-{setting}.jsonl")]) == 0
    assert cli.main(["infer", *[a.format(d=d) for a in BENCH], "--limit", "2", "--out", str(d / "p-resume.jsonl")]) == 0
    shutil.copy(d / "p-resume.jsonl", d / "p-badcfg.jsonl")
    (d / "p-badcfg.config.json").write_text("{not json")
    shutil.copytree(bench, d / "bench-edit")
    assert cli.main(["infer", "--bench", str(d / "bench-edit"), "--setting", "som", *quiet,
                     "--out", str(d / "p-edit.jsonl")]) == 0
    recs = [json.loads(x) for x in (d / "bench-edit" / "test_som.jsonl").read_text().splitlines()]
    recs[0]["edited"] = True
    (d / "bench-edit" / "test_som.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    shutil.copytree(bench, d / "bench-img")
    assert cli.main(["infer", "--bench", str(d / "bench-img"), "--setting", "som", *quiet,
                     "--out", str(d / "p-img.jsonl")]) == 0
    first_map = sorted((d / "bench-img" / "annotations").iterdir())[0]
    np.save(first_map, np.load(first_map)[::2])  # an instance map replaced by another after the run
    (d / "deep.json").write_text("[" * 100_000)
    (d / "p-som-link.jsonl").symlink_to(d / "p-som.jsonl")
    from unograsp.reasoners.learned.model import DEFAULT_MODEL

    shutil.copy(DEFAULT_MODEL, d / "model-old.json")
    (d / "rep-old").mkdir()
    shutil.copy(d / "p-som.jsonl", d / "rep-old" / "p.jsonl")
    # generated scenes 0-1 (seed 0) for a --start 2 run of another seed
    _cli_ok("generate", "--out", str(d / "g-made"), "--scenes", "2", "--size", "64x64", "--objects", "2-3",
            "--views", "top", "--quiet")
    shutil.copytree(d / "g-made", d / "g-link")
    rgb = sorted((d / "g-link").glob("scene_*/*rgb*.png"))[0]  # one view's colour image, moved out and linked
    (d / "elsewhere-rgb").mkdir()
    shutil.move(rgb, d / "elsewhere-rgb" / rgb.name)
    rgb.symlink_to(d / "elsewhere-rgb" / rgb.name)
    # robot scenes, a good suite, and suites that are wrong in one way each
    _cli_ok("generate", "--out", str(d / "rscenes"), "--scenes", "2", "--seed", "2", "--robot-ready", "--assets",
            "primitives", "--size", "240x180", "--objects", "8-10", "--views", "top", "--quiet")
    suites = d / "suites"
    suites.mkdir()
    _cli_ok("robot", "scenarios", "--scenes", str(d / "rscenes"), "--out", str(suites / "ok.json"), "--n", "3")
    ok = json.loads((suites / "ok.json").read_text())
    s0 = ok["scenarios"][0]

    def suite(name: str, change=None, scenes: Path | None = None, scene_change=None) -> None:
        data = json.loads(json.dumps(ok))
        if scenes is not None:
            shutil.copytree(d / "rscenes", scenes)
            data["scenes"] = str(scenes)
            if scene_change is not None:
                meta = scenes / s0["scene"] / "scene.json"
                _edit_json(meta, meta, scene_change)
        if change is not None:
            change(data, data["scenarios"][0])
        (suites / f"{name}.json").write_text(json.dumps(data))

    suite("target-999", lambda s, x: x.update(target=999))
    suite("target-0", lambda s, x: x.update(target=0))
    suite("target-str", lambda s, x: x.update(target=str(x["target"])))
    suite("target-none", lambda s, x: x.pop("target"))
    suite("num-neg", lambda s, x: x.update(num_objects=-5))
    suite("kmax-neg", lambda s, x: x.update(k_max=-1))
    suite("dup-id", lambda s, x: s.update(scenarios=[x, dict(x)]))
    suite("huge-pose", scenes=d / "rs-huge", scene_change=lambda m: m["objects"][0].update(position=[1e30, 0, 0]))
    suite("nan-pose", scenes=d / "rs-nan", scene_change=lambda m: m["objects"][0].update(position=[float("nan"), 0, 0]))
    suite("no-objects", scenes=d / "rs-none", scene_change=lambda m: m.update(objects=[]))
    suite("pose-str", scenes=d / "rs-posestr", scene_change=lambda m: m["objects"][0].update(position="up"))
    suite("files-up", scenes=d / "rs-filesup",
          scene_change=lambda m: m["views"][0]["files"].update(rgb="../../../../etc/passwd"))
    suite("asset-unknown", scenes=d / "rs-asset",
          scene_change=lambda m: m["objects"][0].update(asset="household:../../../etc/passwd"))
    suite("not-ready", scenes=d / "rs-notready", scene_change=lambda m: m["meta"]["config"].pop("robot_ready"))
    suite("camera", lambda s, x: x.update(camera="side"))
    suite("scenarios-str", lambda s, x: s.update(scenarios="nope"))
    suite("scenarios-ints", lambda s, x: s.update(scenarios=[1, 2]))
    (suites / "deep.json").write_text("[" * 100_000)
    suite("id-up", lambda s, x: x.update(id="../../../../ESCAPED"))
    suite("id-colon", lambda s, x: x.update(id="C:escaped"))
    suite("id-nl", lambda s, x: x.update(id="a\nb"))
    suite("scene-up", lambda s, x: x.update(scene=f"../rscenes/{x['scene']}"))
    # finished runs (one scenario each) to resume wrongly: other options, an edited suite, an edited scene.json
    suite("done", scenes=d / "rs-done")
    suite("edited")
    suite("done-b", scenes=d / "rs-done-b")
    for name, out in (("done", "r-done"), ("edited", "r-edited"), ("done-b", "r-done-scene")):
        _cli_ok("robot", "run", "--suite", str(suites / f"{name}.json"), *ROBOT, "--limit", "1", "--out", str(d / out))
    _edit_json(suites / "edited.json", suites / "edited.json", lambda s: s["scenarios"][0].update(prompt="grasp it"))
    meta = d / "rs-done-b" / s0["scene"] / "scene.json"
    _edit_json(meta, meta, lambda m: m.update(note="edited after the run"))
    # a run whose instance map is then rewritten at the same size (names and sizes cannot tell)
    shutil.copytree(bench, d / "bench-same")
    assert cli.main(["infer", "--bench", str(d / "bench-same"), "--setting", "som", *quiet,
                     "--out", str(d / "p-same.jsonl")]) == 0
    used = json.loads((d / "p-same.jsonl").read_text().splitlines()[0])["image_id"]
    imap = d / "bench-same" / "annotations" / f"image_{used:06d}.npy"
    arr = np.load(imap)
    arr[0, 0] = (arr[0, 0] + 1) % (arr.max() + 1)
    np.save(imap, arr)
    # a robot run with a learned model file, which is then replaced by another model at the same path
    assert cli.main(["train", "learned", "--bench", str(bench), "--out", str(d / "model-a.json"), "--trees", "5",
                     "--quiet"]) == 0
    _cli_ok("robot", "run", "--suite", str(suites / "ok.json"), "--reasoner", "learned", "--model",
            str(d / "model-a.json"), "--quiet", "--no-images", "--limit", "1", "--out", str(d / "r-model"))
    from unograsp.reasoners.learned.model import DEFAULT_MODEL

    shutil.copy(DEFAULT_MODEL, d / "model-a.json")
    # predictions whose confidences and edge probabilities are not probabilities
    recs = [json.loads(x) for x in (d / "p-som.jsonl").read_text().splitlines()]
    for r, c in zip(recs, [7.5, -2, float("nan"), "high", 0.5]):
        r.update(confidence=c, edge_probs={"1>1": 0.9, "x>y": 0.5, "2>1": 3.0})
    (d / "p-conf.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    # a bench whose depth maps are all 700 mm, and recordings with a wrong-sized and an all-NaN depth map
    shutil.copytree(bench, d / "bench-flat")
    for f in (d / "bench-flat" / "depth").iterdir():
        cv2.imwrite(str(f), np.full(cv2.imread(str(f), cv2.IMREAD_UNCHANGED).shape, 700, np.uint16))
    _cli_ok("robot", "run", "--suite", str(suites / "ok.json"), *ROBOT, "--limit", "1", "--out", str(d / "r-rec"),
            "--record", str(d / "rec"))
    for name, depth in (("rec-small", np.full((10, 10), 0.7, np.float32)), ("rec-nan", None)):
        shutil.copytree(d / "rec", d / name)
        for f in (d / name).glob("*/view_*_depth_m.npy"):
            np.save(f, depth if depth is not None else np.full(np.load(f).shape, np.nan, np.float32))
        _edit_json(d / name / "suite.json", d / name / "suite.json", lambda s, n=name: s.update(scenes=str(d / n)))
    # deep JSON where a reader used to raise RecursionError, a 300-character file name, a junk scene folder
    shutil.copytree(d / "rscenes", d / "rs-deep")
    (d / "rs-deep" / "scene_000000" / "scene.json").write_text("[" * 50_000)
    shutil.copytree(d / "rscenes", d / "rs-junk")
    (d / "rs-junk" / "junk").mkdir()
    (d / "rs-junk" / "junk" / "scene.json").write_text("{}")
    (d / "rs-junk" / "junk" / "DONE").write_text("")
    shutil.copytree(d / "scenes", d / "scenes-long")
    first = sorted((d / "scenes-long").iterdir())[0] / "scene.json"
    _edit_json(first, first, lambda m: m["views"][0]["files"].update(rgb="a" * 300 + ".png"))
    shutil.copytree(bench, d / "bench-deepnames")
    (d / "bench-deepnames" / "meta_data" / "name_for_all.json").write_text('{"a": ' * 50_000)
    shutil.copytree(d / "rec", d / "rec-deep")
    for f in (d / "rec-deep").glob("*/executions.jsonl"):
        f.write_text("[" * 50_000 + "\n")
    _edit_json(d / "rec-deep" / "suite.json", d / "rec-deep" / "suite.json",
               lambda s: s.update(scenes=str(d / "rec-deep")))
    shutil.copytree(d / "rec", d / "rec-half")
    for f in (d / "rec-half").glob("*/view_0_rgb.png"):
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    _edit_json(d / "rec-half" / "suite.json", d / "rec-half" / "suite.json",
               lambda s: s.update(scenes=str(d / "rec-half")))
    shutil.copytree(d / "rec", d / "rec-abc")
    for f in (d / "rec-abc").glob("*/executions.jsonl"):
        rows = [json.loads(x) for x in f.read_text().splitlines()]
        rows[0]["outcome"]["disturbance_max_mm"] = "abc"
        f.write_text("".join(json.dumps(r) + "\n" for r in rows))
    _edit_json(d / "rec-abc" / "suite.json", d / "rec-abc" / "suite.json", lambda s: s.update(scenes=str(d / "rec-abc")))
    shutil.copytree(bench, d / "bench-link")
    (d / "elsewhere").mkdir()
    shutil.move(d / "bench-link" / "images_som", d / "elsewhere" / "images_som")
    (d / "bench-link" / "images_som").symlink_to(d / "elsewhere" / "images_som")
    for folder, config in (("pcfg", "{not json"), ("pcfg-none", None)):
        (d / folder).mkdir()
        shutil.copy(d / "p-som.jsonl", d / folder / "preds.jsonl")  # no "_som" in the name: the config must tell
        if config is not None:
            (d / folder / "preds.config.json").write_text(config)
    (d / "r-badcfg").mkdir()
    (d / "r-badcfg" / "run_config.json").write_text("{garbage")
    (d / "r-badres").mkdir()
    (d / "r-badres" / "results.json").write_text('{"mode": ')
    shutil.copytree(d / "r-done", d / "r-badeps")
    (d / "r-badeps" / "episodes.jsonl").write_text(json.dumps({"scenario": "../../../etc", "reasoner": "oracle",
                                                               "result": {"success": True}}) + "\n")


def _bomb_png(path: Path, width: int, height: int) -> None:
    """A valid 1-bit PNG of ``width`` x ``height`` zeros: tens of kB that decode to gigabytes."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    z = zlib.compressobj(9)
    row = bytes(1 + (width + 7) // 8)  # filter byte 0, then the row's bits
    body = b"".join(z.compress(row) for _ in range(height)) + z.flush()
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0))
                     + chunk(b"IDAT", body) + chunk(b"IEND", b""))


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

    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (case.fsize, case.fsize))

    try:
        proc = subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True,
                              env=env, timeout=timeout, cwd=d, start_new_session=True,
                              preexec_fn=limit if case.fsize else None)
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
    kept = Path(case.unchanged.format(d=fixtures)) if case.unchanged else None
    before = kept.read_bytes() if kept else None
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
    if kept:
        assert kept.read_bytes() == before, f"{kept} changed: an input was overwritten"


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
