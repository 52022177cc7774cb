"""``train learned`` on a bench whose val split is empty: it says the model is uncalibrated and records it."""

from __future__ import annotations

import importlib.util
import json
import shutil

import pytest

from unograsp import cli
from unograsp.reasoners.learned.model import load_model

from support import drawn_bench

needs_sklearn = pytest.mark.skipif(importlib.util.find_spec("sklearn") is None, reason="needs scikit-learn")


@needs_sklearn
@pytest.mark.parametrize("empty_val, calibrated", [
    (True, False),   # nothing to calibrate on: a warning on stderr and calibrated: false in the model file
    (False, True),   # the same bench with its val split: calibrated, no warning
])
def test_empty_val_is_said_and_recorded(tmp_path, capsys, empty_val, calibrated):
    bench = drawn_bench(tmp_path / "b", 12, (4, 8), (100, 130))
    if empty_val:
        copy = tmp_path / "empty-val"
        shutil.copytree(bench, copy)
        (copy / "val_GT.json").write_text("[]")
        for setting in ("som", "nlp"):
            (copy / f"val_{setting}.jsonl").write_text("")
        bench = copy
    out = tmp_path / "m.json"
    assert cli.main(["train", "learned", "--bench", str(bench), "--out", str(out), "--trees", "5", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert ("uncalibrated" in err) == (not calibrated)
    assert load_model(out).provenance["calibrated"] is calibrated
    assert json.loads(out.read_text())["provenance"]["calibrated"] is calibrated
