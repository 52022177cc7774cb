"""``robot scenarios`` refuses scenes that ``robot run`` would refuse: those not made ``--robot-ready``."""

from __future__ import annotations

import pytest

from support import gl_problem, run_cli


@pytest.mark.slow
@pytest.mark.sim
@pytest.mark.skipif(gl_problem() is not None, reason="needs MuJoCo and a headless GL")
def test_scenes_not_robot_ready_are_refused(tmp_path):
    scenes = tmp_path / "scenes"
    gen = run_cli("generate", "--out", str(scenes), "--scenes", "1", "--assets", "primitives", "--size", "160x120",
                  "--objects", "5-6", "--views", "top", "--quiet", timeout=600)
    assert gen.returncode == 0, gen.stderr
    proc = run_cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(tmp_path / "suite.json"))
    err = proc.stderr.strip()
    # one line, exit 2, nothing written: the suite would only be refused later by `robot run`
    assert proc.returncode == 2 and len(err.splitlines()) == 1 and "--robot-ready" in err, err
    assert not (tmp_path / "suite.json").exists()
