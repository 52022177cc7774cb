"""``robot run --animate``: a GIF per executed removal that shows the hand or arm acting, and no effect on results.

Everything renders in child processes (tests/support.run_cli); the GIFs are only read here (Pillow).
"""

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from support import gl_problem, robot_scenes, robot_suite, run_cli

pytestmark = pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo and a headless GL ({gl_problem()})")
Image = pytest.importorskip("PIL.Image")
pytest.importorskip("imageio")

NAME = re.compile(r"^(paper|closed(-after(-\d+)+)?)_step\d{2}_\d+\.gif$")


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return robot_suite(robot_scenes(tmp_path_factory.mktemp("animate"), n=3, seed=2, objects="6-8"), n=1)


def _untimed(out: Path) -> tuple[dict, list[dict]]:
    """results.json and every logged row, timings dropped."""
    res = json.loads((out / "results.json").read_text())
    for e in res["reasoners"].values():
        e.pop("seconds_per_step")
    rows = []
    for f in sorted((out / "steps").glob("*.jsonl")):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            r.pop("seconds", None)
            r.get("result", {}).pop("seconds", None)
            rows.append(r)
    return res, rows


def _frames(gif: Path) -> tuple[list[np.ndarray], list[int]]:
    im = Image.open(gif)
    frames, durations = [], []
    for i in range(im.n_frames):
        im.seek(i)
        frames.append(np.asarray(im.convert("RGB"), dtype=np.float64))
        durations.append(int(im.info.get("duration", 0)))
    return frames, durations


@pytest.mark.parametrize("mode, executor, arm", [
    ("closed", "lift", "none"),   # the welded object rising; closed file names carry the removals before
    ("paper", "grasp", "none"),   # the floating jaw
    ("paper", "grasp", "ur5e"),   # the jaw on the UR5e
])
def test_animate_films_each_execution_and_changes_nothing(tmp_path, suite, mode, executor, arm):
    if arm == "ur5e" and importlib.util.find_spec("mink") is None:
        pytest.skip("--arm ur5e needs mink (the robot extra)")
    argv = ["robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--mode", mode, "--executor", executor,
            "--arm", arm, "--quiet"]
    for label, extra in (("plain", []), ("animated", ["--animate"])):
        proc = run_cli(*argv, *extra, "--out", str(tmp_path / label))
        assert proc.returncode == 0, proc.stderr
    plain, animated = _untimed(tmp_path / "plain"), _untimed(tmp_path / "animated")
    assert animated == plain  # recording reads the state between chunks, it never steps
    assert not list((tmp_path / "plain" / "images").rglob("*.gif"))
    executed = [r for r in plain[1] if r.get("executed")]
    # One reasoner: one execution per executed step; a hand that never moved (pinned, no candidate) has no film.
    moved = {(r["step"], r["outcome"]["object_id"]) for r in executed
             if r["outcome"]["stage"] not in ("pinned", "no_candidate", "unplannable")}
    ok = {(r["step"], r["outcome"]["object_id"]) for r in executed if r["outcome"]["success"]}
    assert ok, "no execution succeeded: nothing to see leave the bin, the test proves little"
    gifs = sorted((tmp_path / "animated" / "images").glob("*/*.gif"))
    assert all(NAME.match(g.name) for g in gifs), [g.name for g in gifs]
    named = {tuple(map(int, re.match(r".*_step(\d+)_(\d+)\.gif$", g.name).groups())): g for g in gifs}
    assert set(named) == moved and len(named) == len(gifs)
    for key, g in named.items():
        frames, durations = _frames(g)
        assert len(frames) > 1 and min(durations) > 0, (g.name, durations)
        assert frames[0].shape == (240, 320, 3)
        # The hand (or the lifted object) moves: some frame differs from the first by a visible amount.
        assert max(np.abs(f - frames[0]).mean() for f in frames) > 1.0, g.name
        if key in ok:  # the object left the bin: the last frame is not the first
            assert np.abs(frames[-1] - frames[0]).mean() > 0.3, g.name
