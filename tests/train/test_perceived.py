"""A built bench seen through perception models offline, and the learned reasoner trained on the mix."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from unograsp import cli
from unograsp.reasoners.learned.model import load_model
from unograsp.unobench import UnoBench
from unograsp.unobench.perceived import PerceivedBench, segment_edges

from support import drawn_bench, run_cli

needs_sklearn = pytest.mark.skipif(importlib.util.find_spec("sklearn") is None,
                                   reason="scikit-learn (the learned extra) is not installed")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("perceived"), 24, (4, 8), (120, 160))


def test_ideal_is_the_bench_as_built(tiny):
    bench = UnoBench(tiny)
    seen = PerceivedBench(bench, "ideal")
    for i in bench.image_ids[:5]:
        np.testing.assert_array_equal(seen.depth(i), bench.depth(i))
        np.testing.assert_array_equal(seen.instance_map(i), bench.instance_map(i))


def test_a_degraded_copy_is_repeatable_and_leaves_the_labels_alone(tiny):
    bench = UnoBench(tiny)
    one, two = PerceivedBench(bench, "stereo+ragged"), PerceivedBench(UnoBench(tiny), "stereo+ragged")
    changed = 0
    for i in bench.image_ids[:6]:
        np.testing.assert_array_equal(one.depth(i), two.depth(i))  # another process, the same bytes
        np.testing.assert_array_equal(one.instance_map(i), two.instance_map(i))
        # the requests infer builds read the observation: the degraded arrays, not the bench's ideal ones
        assert one.observed_depth(i) is one.depth(i) and one.observed_instance_map(i) is one.instance_map(i)
        changed += int((one.depth(i) != bench.depth(i)).any()) + int((one.instance_map(i) != bench.instance_map(i)).any())
        assert one.edges(i) == bench.edges(i)  # the labels are the bench's
        assert all(ids == (s,) for s, ids in one.segments(i).items())  # ragged keeps every id
    assert changed >= 6
    assert one.gt("test") == bench.gt("test")


# (object edges (obstructed, obstructor), segment -> objects it covers, expected segment edges)
SEGMENT_EDGES = [
    # identity: the same edges
    ({(1, 2)}, {1: (1,), 2: (2,)}, {(1, 2)}),
    # 3 merged into 2: 2's segment inherits the edge of 3 onto 1
    ({(1, 3)}, {1: (1,), 2: (2, 3)}, {(1, 2)}),
    # an edge inside a merged segment disappears (a segment does not obstruct itself)
    ({(2, 3)}, {2: (2, 3)}, set()),
    # 1 split into 1 and 9: both parts are obstructed by 2
    ({(1, 2)}, {1: (1,), 9: (1,), 2: (2,)}, {(1, 2), (9, 2)}),
    # a missed object (no segment covers 2): its edges are gone
    ({(1, 2)}, {1: (1,)}, set()),
]


@pytest.mark.parametrize("edges,covers,expected", SEGMENT_EDGES)
def test_segment_edges(edges, covers, expected):
    assert segment_edges(edges, covers) == expected


@needs_sklearn
def test_training_on_a_mix_sees_each_view_once_per_perception(tiny, tmp_path):
    base, mixed = tmp_path / "ideal.json", tmp_path / "mix.json"
    assert cli.main(["train", "learned", "--bench", str(tiny), "--out", str(base), "--trees", "10", "--quiet"]) == 0
    assert cli.main(["train", "learned", "--bench", str(tiny), "--out", str(mixed), "--trees", "10", "--quiet",
                     "--perception", "ideal, stereo+ragged,structured_light,ideal"]) == 0
    p0, p1 = load_model(base).provenance, load_model(mixed).provenance
    assert p1["perception"] == ["ideal", "stereo+ragged", "structured_light"]  # duplicates dropped, order kept
    assert p1["train_views"] == 3 * p0["train_views"] and p1["val_views"] == 3 * p0["val_views"]
    assert p1["val_queries"] == 3 * p0["val_queries"]
    assert json.loads(base.read_text())["trees"] != json.loads(mixed.read_text())["trees"]


@needs_sklearn
def test_training_one_perception_per_view_sees_each_view_once(tiny, tmp_path):
    base, mixed = tmp_path / "ideal.json", tmp_path / "per_view.json"
    assert cli.main(["train", "learned", "--bench", str(tiny), "--out", str(base), "--trees", "10", "--quiet"]) == 0
    assert cli.main(["train", "learned", "--bench", str(tiny), "--out", str(mixed), "--trees", "10", "--quiet",
                     "--perception", "ideal,stereo+ragged,structured_light", "--perception-per-view"]) == 0
    p0, p1 = load_model(base).provenance, load_model(mixed).provenance
    assert p1["perception_per_view"] is True and p0["perception_per_view"] is False
    assert p1["train_views"] == p0["train_views"] and p1["val_views"] == p0["val_views"]  # one copy, not three
    counts = p1["views_per_perception"]
    assert sum(counts.values()) == p1["train_views"] + p1["val_views"]
    assert all(counts[p] > 0 for p in ("ideal", "stereo+ragged", "structured_light")), counts
    assert json.loads(base.read_text())["trees"] != json.loads(mixed.read_text())["trees"]


class _Mapped:
    """A bench as far as the per-view draw reads one: image id -> (scene id, view id)."""

    def __init__(self, n: int) -> None:
        self.mapping = {i: (f"scene_{i // 2:06d}", i % 2) for i in range(n)}


def test_the_per_view_draw_is_the_views_own_and_even():
    from unograsp.train.learned import perception_of_view

    mix = ("ideal", "stereo+ragged", "structured_light")
    bench = _Mapped(3000)
    drawn = [perception_of_view(bench, i, mix) for i in range(3000)]
    # Only the scene and view decide: the same image under another id draws the same.
    moved = _Mapped(0)
    moved.mapping = {7: bench.mapping[123]}
    assert perception_of_view(moved, 7, mix) == drawn[123]
    # Even over the mix: each third within 5 standard deviations (sd about 26 here).
    for p in mix:
        assert abs(drawn.count(p) - 1000) < 130, (p, drawn.count(p))
    # A one-model mix is that model for every view.
    assert {perception_of_view(bench, i, ("stereo",)) for i in range(50)} == {"stereo"}


@pytest.mark.parametrize("value", [
    # not a model
    "ideal,fisheye",
    # two sensors in one perception
    "stereo+structured_light",
    # an empty entry
    "ideal,,stereo",
])
def test_bad_perception_is_one_line_exit_2(tiny, tmp_path, value):
    proc = run_cli("train", "learned", "--bench", str(tiny), "--out", str(tmp_path / "m.json"), "--perception", value)
    assert proc.returncode == 2, proc.stderr
    assert "--perception" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


# One perception seen two ways: in memory (PerceivedBench, what training and bench_perception.py read) and as an
# offline copy read back (degrade_bench, what `infer` on a degraded copy reads). Same bytes, or the same
# perception would train and test on other noise.
ONE_DEGRADER = [
    # a sensor alone: noise, shadow and holes; the copy stores whole millimetres, so must the memory
    "stereo",
    # the other sensor: whole millimetres already, but the float read back must match bit for bit
    "structured_light",
    # a segmenter alone: depth is the bench's own, the map is degraded
    "ragged",
    # the training mix's degraded member
    "stereo+ragged",
    # merges and splits: segment -> object mappings must agree too
    "structured_light+realistic",
]


@pytest.mark.parametrize("perception", ONE_DEGRADER)
def test_the_offline_copy_and_perceived_bench_give_the_same_bytes(tiny, tmp_path, perception):
    from unograsp.unobench.perceive import degrade_bench

    bench = UnoBench(tiny)
    degrade_bench(tiny, tmp_path / "copy", perception)
    copy, seen = UnoBench(tmp_path / "copy"), PerceivedBench(bench, perception)
    for i in bench.image_ids[:6]:
        a, b = copy.observed_depth(i), seen.depth(i)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), i
        a, b = copy.observed_instance_map(i), seen.instance_map(i)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), i
        stored = copy.segments(i)  # None where every segment is its own object
        assert (stored or {int(k): (int(k),) for k in np.unique(a) if k}) == seen.segments(i), i


def test_the_two_bench_scripts_score_the_same_observation(tiny, tmp_path, monkeypatch):
    """bench_perception.py (in memory) and bench_robustness.py table (a copy, then `infer`) give the same figures."""
    from pathlib import Path

    bench_dir = str(Path(__file__).resolve().parents[2] / "benchmarks")
    monkeypatch.syspath_prepend(bench_dir)
    import bench_perception
    import bench_robustness

    out_mem, out_copy = tmp_path / "mem.json", tmp_path / "copy.json"
    assert bench_perception.main(["--bench", str(tiny), "--split", "train", "--perception", "stereo+ragged",
                                  "--reasoner", "geometric", "--json", str(out_mem)]) == 0
    assert bench_robustness.main(["table", "--bench", str(tiny), "--work", str(tmp_path / "work"), "--split", "train",
                                  "--perceptions", "stereo+ragged", "--reasoners", "geometric",
                                  "--json", str(out_copy)]) == 0
    mem, copy = json.loads(out_mem.read_text())["rows"][0], json.loads(out_copy.read_text())["rows"][0]
    assert mem["n"] == copy["n"] > 20
    for key in ("balanced", "balanced_ci", "hard", "images"):
        assert mem[key] == copy[key], key


def test_compare_pairs_two_runs_on_their_queries(tiny, tmp_path, monkeypatch, capsys):
    """bench_perception.py compare: B minus A on the same queries, zero against itself."""
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_perception

    a = tmp_path / "a.json"
    assert bench_perception.main(["--bench", str(tiny), "--split", "train", "--perception", "ideal,ragged",
                                  "--reasoner", "geometric", "--json", str(a)]) == 0
    rows = json.loads(a.read_text())["rows"]
    ideal, frayed = rows[0]["queries"], rows[1]["queries"]
    assert len(ideal) == rows[0]["n"] > 20
    same = bench_perception.paired_difference(ideal, ideal)
    assert same["balanced"] == 0 and same["balanced_ci"] == [0, 0]
    d = bench_perception.paired_difference(ideal, frayed)
    assert d["balanced"] == pytest.approx(rows[1]["balanced"] - rows[0]["balanced"])
    assert d["balanced_ci"][0] <= d["balanced"] <= d["balanced_ci"][1]
    capsys.readouterr()
    assert bench_perception.main(["compare", str(a), str(a)]) == 0
    out = capsys.readouterr().out
    assert "| ideal | geometric | geometric | +0.0 [+0.0, +0.0]" in out
    assert bench_perception.main(["compare", str(a), str(tmp_path / "missing.json")]) == 2
