"""What keeps ``unograsp eval`` fast, checked on the messy case: nothing heavy is loaded that is not needed.

The evaluator has one code path per fact (numpy's mean, rich's table, the
one map loader, the general text parsers); its speed comes from what it
leaves out: scipy.optimize is loaded only for an assignment the exact hand
solver cannot take, and each instance map is opened once.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from unograsp.evaluation.evaluate import evaluate
from unograsp.evaluation.readers import load_gt, load_predictions
from unograsp.testing import messy
from unograsp.unobench.masks import MaskLoader

_PROBE = """
import sys
from unograsp.cli import main
code = main(sys.argv[1:])
print("MODULES", "scipy.optimize" in sys.modules, "torch" in sys.modules)
raise SystemExit(code)
"""


# (setting, extra arguments): both settings of the CLI on the messy case
CLI_CASES = [
    ("som", []),  # SoM: no maps
    ("nlp", ["--masks", "annotations"]),  # NLP: maps read through MaskLoader
]


@pytest.mark.parametrize("setting, extra", CLI_CASES)
def test_eval_of_the_messy_case_loads_no_scipy(tmp_path, setting, extra):
    messy.make_case(21, 60).write(tmp_path)
    extra = [str(tmp_path / e) if e == "annotations" else e for e in extra]
    proc = subprocess.run([sys.executable, "-c", _PROBE, "eval", "--gt", str(tmp_path / "GT.json"), "--pred",
                           str(tmp_path / f"{setting}.jsonl"), "--setting", setting, *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "MODULES False False" in proc.stdout
    assert "Balanced SR-F1" in proc.stdout


def test_each_instance_map_is_loaded_once(tmp_path):
    case = messy.make_case(22, 40)
    case.write(tmp_path)
    loader = MaskLoader(tmp_path / "annotations", max_cached=2)
    res = evaluate(load_gt(tmp_path / "GT.json"), load_predictions(tmp_path / "nlp.jsonl").records, "nlp",
                   instance_map_loader=loader, per_query=False)
    assert res["coverage"]["scored"] > 200
    # every map present is loaded once, also for the records that join no query (visited among their image's)
    assert loader.loads == len(case.maps) - len(case.missing_maps)
    json.dumps(res)
