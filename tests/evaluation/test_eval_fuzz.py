"""Fuzzing the eval readers: random bytes and random JSON never end in a traceback (exit 0 or one line and 2)."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from unograsp import cli

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True) | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
# Values placed under the keys the readers look at, so that records get past the first checks.
KEYS = ("image_id", "query_object", "occlusion_paths", "top_objects", "new_difficulty", "image", "model_output",
        "test_index", "output")
RECORDS = st.dictionaries(st.sampled_from(KEYS), JSON | st.integers(0, 3), max_size=6)
GOOD_GT = [{"image_id": 1, "query_object": 1, "occlusion_paths": [[2, 1]], "top_objects": [2],
            "new_difficulty": "Easy"}]


def _run(tmp, gt_bytes: bytes, pred_bytes: bytes, extra=()) -> None:
    (tmp / "GT.json").write_bytes(gt_bytes)
    (tmp / "pred.jsonl").write_bytes(pred_bytes)
    code = cli.main(["eval", "--gt", str(tmp / "GT.json"), "--pred", str(tmp / "pred.jsonl"), *extra])
    assert code in (0, 2)


def _setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "annotations").mkdir()
    np.save(tmp / "annotations" / "image_000001.npy", np.arange(12, dtype=np.int32).reshape(3, 4))
    (tmp / "annotations" / "image_000002.npy").write_bytes(b"\x93NUMPY garbage")  # an unreadable map
    return tmp


SETTINGS = [["--setting", "som"], ["--setting", "nlp", "--masks", "{t}/annotations"], ["--challenge"],
            ["--protocol", "both", "--setting", "nlp", "--masks", "{t}/annotations", "--real-crop"]]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gt=st.binary(max_size=300), pred=st.binary(max_size=300), which=st.integers(0, len(SETTINGS) - 1))
def test_random_bytes(tmp_path_factory, gt, pred, which):
    tmp = _setup(tmp_path_factory)
    _run(tmp, gt, pred, [a.format(t=tmp) for a in SETTINGS[which]])
    # random bytes as predictions against a good GT too
    _run(tmp, json.dumps(GOOD_GT).encode(), pred, [a.format(t=tmp) for a in SETTINGS[which]])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gt=st.lists(RECORDS, max_size=4) | JSON, preds=st.lists(RECORDS | JSON, max_size=5),
       which=st.integers(0, len(SETTINGS) - 1))
def test_random_json(tmp_path_factory, gt, preds, which):
    tmp = _setup(tmp_path_factory)
    pred_text = "".join(json.dumps(p) + "\n" for p in preds).encode()
    _run(tmp, json.dumps(gt).encode(), pred_text, [a.format(t=tmp) for a in SETTINGS[which]])
    _run(tmp, json.dumps(GOOD_GT + (gt if isinstance(gt, list) else [])).encode(), pred_text,
         [a.format(t=tmp) for a in SETTINGS[which]])
