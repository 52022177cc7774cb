"""Random bytes and random JSON into the `infer --resume` and `plan` readers: never a traceback.

Seeded, so a failure reproduces; each case is either accepted (exit 0) or
refused with exit 2 and one line, and a resumed prediction file always ends
with exactly one valid record per query.
"""

from __future__ import annotations

import json
import random
import string
from pathlib import Path

import numpy as np
import pytest

from unograsp import cli
from unograsp.infer import read_done

from support import drawn_bench

N_CASES = 60


def random_json(rng: random.Random, depth: int = 0):
    """A random JSON value, nested a few levels, with the keys a prediction record has mixed in."""
    kinds = ["int", "float", "str", "bool", "null"] + (["list", "dict"] if depth < 4 else [])
    kind = rng.choice(kinds)
    if kind == "int":
        return rng.choice([0, 1, -1, 2**63, rng.randint(-5, 50)])
    if kind == "float":
        return rng.choice([0.5, -1.5, 1e308, float("1e-9")])
    if kind == "str":
        return "".join(rng.choice(string.printable + "éß中") for _ in range(rng.randint(0, 12)))
    if kind == "bool":
        return rng.random() < 0.5
    if kind == "null":
        return None
    if kind == "list":
        return [random_json(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    keys = ["index", "model_output", "image_id", "human", "error", "x"]
    return {rng.choice(keys): random_json(rng, depth + 1) for _ in range(rng.randint(0, 5))}


def random_blob(rng: random.Random) -> bytes:
    """Random bytes, random JSON lines, or a valid-looking record with a twist."""
    kind = rng.randrange(4)
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
    if kind == 1:
        return b"".join(json.dumps(random_json(rng)).encode() + b"\n" for _ in range(rng.randint(1, 6)))
    if kind == 2:
        return b"[" * rng.randint(1, 100_000)  # nesting deep enough to exhaust a recursive parser
    rec = {"index": rng.choice([0, 1, "1", -1, 1.5, True, None]), "model_output": random_json(rng)}
    return (json.dumps(rec) + rng.choice(["\n", "", "\n\xff"])).encode(errors="surrogateescape")


@pytest.mark.parametrize("seed", range(N_CASES))
def test_read_done_never_raises(tmp_path, seed):
    rng = random.Random(seed)
    path = tmp_path / "p.jsonl"
    path.write_bytes(random_blob(rng))
    done, good, _ = read_done(path)
    assert 0 <= good <= path.stat().st_size
    assert all(isinstance(i, int) and i >= 0 and isinstance(r, dict) for i, r in done.items())


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("fuzzbench"), 6, (3, 5), (80, 100))


@pytest.mark.parametrize("seed", range(0, N_CASES, 4))
def test_infer_resumes_from_any_file(bench, tmp_path, capsys, seed):
    rng = random.Random(seed)
    out = tmp_path / "p.jsonl"
    out.write_bytes(random_blob(rng))
    if rng.random() < 0.5:  # sometimes a config beside it that is garbage too
        out.with_name("p.config.json").write_bytes(random_blob(rng))
    code = cli.main(["infer", "--bench", str(bench), "--setting", "som", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        assert len(err.strip().splitlines()) == 1
        return
    recs = [json.loads(line) for line in out.read_bytes().splitlines() if line.strip()]
    n = json.loads(out.with_name("p.config.json").read_text())["queries"]
    valid = [r for r in recs if isinstance(r.get("index"), int) and 0 <= r["index"] < n]
    assert sorted(r["index"] for r in valid) == list(range(n))


def _plan_inputs(d: Path):
    import cv2

    from unograsp.testing.drawn import Shape, view_from_shapes

    view = view_from_shapes((40, 60), [Shape(1, (5, 5, 30, 30), depth=0.9), Shape(2, (20, 10, 50, 35), depth=0.85)])
    cv2.imwrite(str(d / "rgb.png"), view.rgb[:, :, ::-1])
    cv2.imwrite(str(d / "depth.png"), np.round(view.depth * 1000).astype(np.uint16))
    np.save(d / "masks.npy", view.instance_map)
    (d / "names.json").write_text(json.dumps({"1": "red box", "2": "blue box"}))
    return {"rgb": d / "rgb.png", "depth": d / "depth.png", "masks": d / "masks.npy", "names": d / "names.json"}


@pytest.mark.parametrize("seed", range(N_CASES))
def test_plan_reads_any_file_without_a_traceback(tmp_path, capsys, seed):
    rng = random.Random(seed)
    files = _plan_inputs(tmp_path)
    which = rng.choice(sorted(files))
    blob = random_blob(rng)
    if rng.random() < 0.3 and which != "names":  # a real header, random contents
        arr = rng.choice([np.frombuffer(blob.ljust(8, b"\0")[:8], np.uint8), np.array(random_json(rng), dtype=object)])
        try:
            np.save(files[which].with_suffix(".npy"), arr, allow_pickle=True)
            files[which] = files[which].with_suffix(".npy")
        except (ValueError, TypeError):
            files[which].write_bytes(blob)
    else:
        files[which].write_bytes(blob)
    code = cli.main(["plan", "--rgb", str(files["rgb"]), "--depth", str(files["depth"]), "--masks",
                     str(files["masks"]), "--names", str(files["names"]), "--query", "grasp the red box"])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and err.startswith("unograsp plan: error: ")
