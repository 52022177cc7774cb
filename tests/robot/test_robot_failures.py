"""benchmarks/robot_failures.py: an invalid step is sorted by the edge its answer got wrong."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from robot_failures import kinds_of, main, tally  # noqa: E402

TRUTH = {"tops": [5], "ancestors": [5, 9]}  # 5 lies on 9, 9 on the target 3


def step(predicted, valid=False, conf=0.5):
    return {"step": 0, "scenario": "000_easy_scene_000001_t3", "reasoner": "learned", "valid": valid,
            "predicted": predicted, "truth": TRUTH, "confidence": conf}


@pytest.mark.parametrize("predicted,valid,kinds", [
    ([5], True, set()),
    ([5, 7], False, {"invented"}),      # 7 is on nothing of the target's path
    ([9], False, {"covered"}),          # 9 obstructs the target but 5 still lies on it
    ([3], False, {"target"}),
    ([], False, {"empty"}),
    ([7, 9], False, {"invented", "covered"}),
])
def test_kinds(predicted, valid, kinds):
    assert kinds_of(step(predicted, valid)) == kinds


def test_tally_and_bad_folder(tmp_path, capsys):
    run = tmp_path / "run" / "seed1" / "steps"
    run.mkdir(parents=True)
    rows = [step([7], conf=0.4), step([5], True), {"episode_done": "paper:learned", "result": {}},
            step([9], conf=0.8), {"episode_done": "paper:learned", "result": {}}]
    (run / "a.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    got = tally([tmp_path / "run"])["learned"]
    assert got["episodes"] == 2 and got["invented"] == [0.4] and got["covered"] == [0.8] and got["target"] == []
    assert main([str(tmp_path)]) == 2
    assert "no steps" in capsys.readouterr().err
