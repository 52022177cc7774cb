"""`unograsp.runs`, the one home of what resumable commands share, and the issue-17 classes it closes.

Names and paths from input files (safe_name, inside), the crash-safe JSONL
log, atomic files, the exclusive output lock (a second writer is refused
naming the holder), and what the report and the evaluator make of hostile
or odd input (escaped HTML with a CSP, a UTF-8 BOM).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from unograsp import cli
from unograsp.errors import UsageError
from unograsp.runs import (JsonlLog, OutputLock, check_disjoint, check_resume, differences, fingerprint, inside,
                           normal_url, png_ok, safe_name, settings_identity, write_bytes_atomic)

from support import drawn_bench

SRC = Path(__file__).resolve().parents[2] / "src"


@pytest.mark.parametrize("name, ok", [
    ("000_easy_scene_000001_t8", True),   # a suite's own ids
    ("oracle", True),                     # a reasoner name
    ("café-ü", True),                     # non-ASCII letters are fine
    ("../../../../ESCAPED", False),       # climbs out of OUT/steps
    ("a/b", False),                       # a separator
    ("a\\b", False),                      # a Windows separator
    ("..", False),                        # the parent itself
    ("x..y", False),                      # '..' anywhere
    ("C:stream", False),                  # a drive or an NTFS stream
    (".hidden", False),                   # a hidden file (and '.')
    ("a\nb", False),                      # a control character
    ("a\x00b", False),                    # NUL
    ("a\u202eb", False),                  # a bidi override (format character)
    ("", False),                          # empty
    ("x" * 201, False),                   # longer than a file name may be, with a suffix
    (7, False),                           # not a string
    (None, False),                        # missing
])
def test_safe_name(name, ok):
    if ok:
        assert safe_name(name, "id") == name
    else:
        with pytest.raises(UsageError, match="^id: "):
            safe_name(name, "id")


@pytest.mark.parametrize("rel, ok", [
    ("images/image_000001.png", True),    # a record's image
    ("./images/x.png", True),             # a harmless dot
    ("images/../images/x.png", True),     # climbs and comes back: still inside
    ("../secret/x.png", False),           # one level out
    ("../../../../etc/passwd", False),    # far out
    ("/etc/passwd", False),               # absolute
    ("link/passwd", False),               # a symbolic link that leads out
    ("", False),                          # empty
    (["images/x.png"], False),            # not a string
    ("a\x00b", False),                    # NUL
])
def test_inside(tmp_path, rel, ok):
    root = tmp_path / "bench"
    (root / "images").mkdir(parents=True)
    (root / "link").symlink_to("/etc")
    if ok:
        assert inside(root, rel, "record 1") .is_relative_to(root.resolve())
    else:
        with pytest.raises(UsageError, match="^record 1: "):
            inside(root, rel, "record 1")


@pytest.mark.parametrize("data, records, damaged, left", [
    (b"", [], 0, b""),                                                          # empty
    (b'{"a": 1}\n{"a": 2}\n', [{"a": 1}, {"a": 2}], 0, None),                   # whole
    (b'{"a": 1}\n{"a": 2', [{"a": 1}], 0, b'{"a": 1}\n'),                       # a torn last line is cut off
    (b'{"a": 1}\n{"a": \n{"a": 3}\n', [{"a": 1}, {"a": 3}], 1, None),          # a damaged middle line is skipped
    (b'{"a": 1}\n[1, 2]\n', [{"a": 1}], 1, None),                               # not an object: damaged
    (b'{"a": 1}\n' + b"[" * 100_000 + b"\n", [{"a": 1}], 1, None),             # nesting beyond reason
    (b'\xff\xfe\n{"a": 1}\n', [{"a": 1}], 1, None),                             # not UTF-8
    (b'{"b": 1}\n{"a": 1}\n', [{"a": 1}], 1, None),                             # refused by accept
])
def test_jsonl_log_reading(tmp_path, data, records, damaged, left):
    path = tmp_path / "log.jsonl"
    path.write_bytes(data)
    log = JsonlLog(path, accept=lambda r: r if "a" in r else None)
    assert log.records == records and log.damaged == damaged
    assert path.read_bytes() == (data if left is None else left)
    log.append({"a": 9})  # appends start on a line of their own
    log.close()
    assert JsonlLog(path, accept=lambda r: r).records[-1] == {"a": 9}


def test_jsonl_log_rewrite_drops_damaged_lines(tmp_path):
    path = tmp_path / "log.jsonl"
    path.write_bytes(b'{"a": 1}\nxx\n{"a": 2}\n')
    log = JsonlLog(path)
    log.rewrite(log.records)
    assert path.read_bytes() == b'{"a": 1}\n{"a": 2}\n' and log.damaged == 0


def test_atomic_write_keeps_the_old_file_when_it_fails(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_bytes_atomic(path, "not bytes")  # fails half-way: the old file stays, no temporary is left
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


@pytest.mark.parametrize("cut, ok", [(None, True), (-1, False), (-12, False), (40, False), (8, False)])
def test_png_ok_spots_a_cut_short_png(tmp_path, cut, ok):
    import numpy as np

    from unograsp.scene import encode_png

    data = encode_png(np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "x.png").write_bytes(data if cut is None else data[:cut])
    assert png_ok(tmp_path / "x.png") is ok


@pytest.mark.parametrize("a, b, same", [
    # case and a trailing slash are spelling, not another server
    ("HTTP://LocalHost:8000/v1/", "http://localhost:8000/v1", True),
    # the scheme's default port is the same port
    ("http://example.org:80/v1", "http://example.org/v1", True),
    ("https://example.org:443", "https://example.org/", True),
    # another host is another server, even if it is this machine under another name
    ("http://127.0.0.1:8000/v1", "http://localhost:8000/v1", False),
    # another port, another path, another scheme
    ("http://localhost:8000/v1", "http://localhost:8001/v1", False),
    ("http://localhost:8000/v1", "http://localhost:8000/v2", False),
    ("http://localhost:8000/v1", "https://localhost:8000/v1", False),
    # IPv6 literals keep their brackets
    ("http://[::1]:8000/v1/", "http://[::1]:8000/v1", True),
])
def test_normal_url(a, b, same):
    assert (normal_url(a) == normal_url(b)) is same


@pytest.mark.parametrize("out, inp, refused", [
    # the same file, by name and through a symbolic link
    ("p.jsonl", "p.jsonl", True),
    ("link.jsonl", "p.jsonl", True),
    # a hard link is the same file under another name
    ("hard.jsonl", "p.jsonl", True),
    # a file inside an input folder, and a folder holding an input
    ("bench/new.json", "bench", True),
    (".", "p.jsonl", True),
    # a sibling is fine
    ("q.jsonl", "p.jsonl", False),
    ("bench2", "bench", False),
])
def test_check_disjoint(tmp_path, monkeypatch, out, inp, refused):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.jsonl").write_text("{}\n")
    (tmp_path / "bench").mkdir()
    (tmp_path / "link.jsonl").symlink_to(tmp_path / "p.jsonl")
    os.link(tmp_path / "p.jsonl", tmp_path / "hard.jsonl")
    if refused:
        with pytest.raises(UsageError, match="--in"):
            check_disjoint([("--out", out)], [("--in", inp)])
    else:
        check_disjoint([("--out", out)], [("--in", inp)])


def test_settings_identity_hashes_a_model_file_and_normalises_the_url(tmp_path):
    model = tmp_path / "m.json"
    model.write_text("one")
    a = settings_identity({"model": str(model), "base_url": "http://LOCALHOST/v1/", "rpm": 5}, ["rpm"])
    model.write_text("two")  # the same path, other content: another identity
    b = settings_identity({"model": str(model), "base_url": "http://localhost/v1"}, ["rpm"])
    assert a["base_url"] == b["base_url"] and "rpm" not in a
    assert a["model"]["path"] == b["model"]["path"] and a["model"]["sha256"] != b["model"]["sha256"]
    # a model id that is no file stays as given
    assert settings_identity({"model": "gpt-x"})["model"] == "gpt-x"


@pytest.mark.parametrize("old, new, diff", [
    ({"a": 1}, {"a": 1}, []),                                   # the same
    ({"a": 1}, {"a": 2}, ["a"]),                                # a value
    ({"c": {"seed": 0, "w": 1}}, {"c": {"seed": 7, "w": 1}}, ["c.seed"]),  # nested: named to the leaf
    ({"a": 1}, {"a": 1, "arm": "ur5e"}, ["arm"]),               # a key on one side only
])
def test_differences(old, new, diff):
    assert differences(old, new) == diff
    if diff:
        with pytest.raises(UsageError, match=", ".join(diff)):
            check_resume(old, new, "OUT")


def test_fingerprint_holds_the_package_version():
    from unograsp import __version__

    assert fingerprint(x=(1, 2))["unograsp"] == __version__ and fingerprint(x=(1, 2))["x"] == [1, 2]


# ------------------------------------------------------------------ one writer

def _holder(path: Path) -> subprocess.Popen:
    """A child process that holds the lock on ``path`` until killed."""
    code = ("import sys, time\nfrom unograsp.runs import OutputLock\n"
            f"OutputLock({str(path)!r}).acquire()\nprint('held', flush=True)\ntime.sleep(120)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(SRC)))
    assert proc.stdout.readline().strip() == "held"
    return proc


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("runsbench"), 6, (3, 5), (80, 100))


# infer on its prediction file; generate on its scene folder (as a second `generate --resume` would); a bare folder
@pytest.mark.parametrize("kind", ["infer", "generate", "folder"])
def test_a_second_writer_is_refused_naming_the_holder(bench, tmp_path, capsys, kind):
    out = tmp_path / ("p.jsonl" if kind == "infer" else "run")
    if kind != "infer":
        out.mkdir()
    holder = _holder(out)
    try:
        if kind == "infer":
            code = cli.main(["infer", "--bench", str(bench), "--setting", "som", "--no-progress", "--out", str(out)])
            err = capsys.readouterr().err
            assert code == 2 and f"pid {holder.pid}" in err and len(err.strip().splitlines()) == 1
            assert not out.exists()  # refused before it wrote anything
        elif kind == "generate":  # in a child: the generator would load GL into this process otherwise
            proc = subprocess.run([sys.executable, "-m", "unograsp.cli", "generate", "--out", str(out), "--scenes", "1",
                                   "--size", "64x64", "--objects", "2-3", "--views", "top", "--quiet", "--resume"],
                                  capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(SRC)))
            assert proc.returncode == 2 and f"pid {holder.pid}" in proc.stderr, proc.stderr
            assert [p.name for p in out.iterdir()] == [".unograsp.lock"]  # nothing made beside the holder's lock
        else:
            with pytest.raises(UsageError, match=f"pid {holder.pid}"):
                OutputLock(out).acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with OutputLock(out):  # the kernel freed the killed holder's lock: no stale lock is left
        pass
    assert not any(p.name.endswith(".lock") for p in tmp_path.rglob("*"))


def test_two_infer_processes_on_one_output_write_each_record_once(bench, tmp_path):
    out = tmp_path / "p.jsonl"
    argv = [sys.executable, "-m", "unograsp.cli", "infer", "--bench", str(bench), "--setting", "som", "--split",
            "train", "--no-progress", "--batch-size", "1", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    procs = [subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    codes = [p.wait(timeout=120) for p in procs]
    assert sorted(codes) in ([0, 0], [0, 2])  # the second is refused, or starts after the first finished
    idx = [json.loads(x)["index"] for x in out.read_text().splitlines()]
    assert len(idx) == len(set(idx))


# ------------------------------------------------------------------ output of hostile or odd input

def test_report_escapes_every_value_and_forbids_scripts(bench, tmp_path):
    hostile = tmp_path / "bench"
    import shutil

    shutil.copytree(bench, hostile)
    gt = json.loads((hostile / "test_GT.json").read_text())
    for row in gt:
        row["new_difficulty"] = "<script>alert(1)</script>"
    (hostile / "test_GT.json").write_text(json.dumps(gt))
    pred = tmp_path / "p.jsonl"
    assert cli.main(["infer", "--bench", str(hostile), "--setting", "som", "--no-progress", "--out", str(pred)]) == 0
    assert cli.main(["report", "--bench", str(hostile), "--pred", str(pred), "--out", str(tmp_path / "rep")]) == 0
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "<script" not in page.lower() and "&lt;script&gt;" in page
    assert "Content-Security-Policy" in page and "default-src 'none'" in page


@pytest.mark.parametrize("bom_in", ["pred", "gt", "both"])
def test_eval_accepts_a_utf8_bom(bench, tmp_path, capsys, bom_in):
    pred = tmp_path / "p.jsonl"
    assert cli.main(["infer", "--bench", str(bench), "--setting", "som", "--no-progress", "--out", str(pred)]) == 0
    gt = bench / "test_GT.json"
    def figures(gt_path, pred_path, name):
        assert cli.main(["eval", "--gt", str(gt_path), "--pred", str(pred_path), "--setting", "som",
                         "--json", str(tmp_path / name)]) == 0
        res = json.loads((tmp_path / name).read_text())
        return res["groups"], res["balanced_sr_f1"], res["coverage"], res.get("malformed_lines")

    plain = figures(gt, pred, "plain.json")
    files = {"pred": pred, "gt": gt}
    for key in ("pred", "gt") if bom_in == "both" else (bom_in,):
        copy = tmp_path / f"bom-{files[key].name}"
        copy.write_bytes(b"\xef\xbb\xbf" + files[key].read_bytes())
        files[key] = copy
    # the same figures, every prediction read (the first line is not lost to the BOM, the GT not refused)
    assert figures(files["gt"], files["pred"], "bom.json") == plain


# A on B on the target (drawn shapes, no simulator): 3 covers 2, which covers 1, the target.
STACK = [
    {"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
    {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"},
    {"id": 3, "box": (60, 30, 95, 75), "depth": 0.7, "colour": "green", "category": "box"},
]


def test_robot_resume_redraws_a_cut_short_step_image(tmp_path):
    from unograsp.robot.fake import FakeRobot
    from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog

    SCENARIO = Scenario("stack", "none", 1, "grasp the red box", "Medium", 2, 2, 3)

    class Fixed:
        """Always names object 3, the free top: a valid first step, an invalid second one (two images)."""

        name = "fixed"
        inputs = frozenset()

        def reason(self, requests):
            return ["<answer>[3]</answer>"] * len(requests)

    def oracle():
        return Contestant("fixed", lambda *_: Fixed())

    images, log = tmp_path / "images", tmp_path / "log.jsonl"
    Episode(FakeRobot(STACK), SCENARIO, [oracle()], StepLog(log), images=images).run_paper()
    frames = sorted(images.rglob("*.png"))
    assert frames and all(png_ok(f) for f in frames)
    whole = frames[0].read_bytes()
    frames[0].write_bytes(whole[: len(whole) // 2])  # a disk-full stop mid-write, from before atomic writes
    mtimes = {f: f.stat().st_mtime_ns for f in frames[1:]}
    time.sleep(0.01)
    Episode(FakeRobot(STACK), SCENARIO, [oracle()], StepLog(log), images=images).run_paper()
    assert png_ok(frames[0]) and frames[0].read_bytes() == whole
    assert {f: f.stat().st_mtime_ns for f in frames[1:]} == mtimes  # whole images are reused as they are


# ------------------------------------------------------------------ a full disk

def _capped(argv: list[str], limit: int) -> subprocess.CompletedProcess:
    """``unograsp ARGV`` with every file capped at ``limit`` bytes (``ulimit -f``): a write past it fails (EFBIG).

    A portable stand-in for a full disk that needs no root and no mount.
    """
    def cap():
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True, env=env,
                          preexec_fn=cap, timeout=300)


def test_infer_on_a_full_disk_is_one_line_exit_1_and_resumes(bench, tmp_path):
    argv = ["infer", "--bench", str(bench), "--setting", "som", "--split", "train", "--no-progress"]
    full = tmp_path / "full.jsonl"
    assert cli.main([*argv, "--out", str(full)]) == 0
    limit = full.stat().st_size // 2
    assert (tmp_path / "full.config.json").stat().st_size < limit, "the case needs a config that fits"
    out = tmp_path / "p.jsonl"
    got = _capped([*argv, "--out", str(out)], limit)
    lines = got.stderr.strip().splitlines()
    assert got.returncode == 1 and len(lines) == 1 and "no space" in lines[0], got.stderr
    data = out.read_bytes()
    assert data and data.endswith(b"\n") and len(data) <= limit  # whole lines only: nothing half-written
    assert all(json.loads(x) for x in data.splitlines())
    assert cli.main([*argv, "--out", str(out)]) == 0  # room again: the same command finishes the job
    assert out.read_bytes() == full.read_bytes()


@pytest.mark.skipif(not __import__("support").gl_ok(), reason="no headless OpenGL for MuJoCo here")
def test_generate_on_a_full_disk_is_one_line_exit_1_and_leaves_no_part(tmp_path):
    out = tmp_path / "scenes"
    got = _capped(["generate", "--out", str(out), "--scenes", "3", "--size", "160x120", "--objects", "4-6",
                   "--views", "top", "--assets", "primitives", "--quiet"], 6000)
    lines = got.stderr.strip().splitlines()
    assert got.returncode == 1 and len(lines) == 1 and "no space" in lines[0], got.stderr
    from unograsp.scene import is_complete

    assert all(is_complete(d) for d in out.glob("scene_*"))  # no half-written scene folder is left


# ------------------------------------------------------------------ a newcomer's first hour

def test_demo_prints_commands_that_paste_back(tmp_path, monkeypatch):
    import io
    import shlex

    from rich.console import Console

    from unograsp.commands import demo

    argv = ["build", "--scenes", str(tmp_path / "a folder with spaces" / "[and brackets]" / ("x" * 90)),
            "--out", str(tmp_path / "bench")]
    out = io.StringIO()
    console = Console(file=out, width=40, force_terminal=False)
    monkeypatch.setattr("unograsp.cli.main", lambda a: 0)
    demo._step(console, argv)
    line = next(x for x in out.getvalue().splitlines() if x.startswith("$ "))
    words = shlex.split(line[2:])
    assert words[-len(argv):] == argv  # the whole command on one line, each argument intact


@pytest.mark.parametrize("dev, steps", [(False, 4), (True, 5)])
def test_setup_prints_a_line_per_step(tmp_path, dev, steps):
    # setup.sh in a copy of scripts/ with stand-ins for dpkg, python3 and the venv's python (nothing installed)
    import shutil

    root = tmp_path / "repo"
    shutil.copytree(Path(__file__).resolve().parents[2] / "scripts", root / "scripts")
    fake = tmp_path / "bin"
    fake.mkdir()
    for name in ("dpkg", "python3"):
        (fake / name).write_text("#!/bin/sh\nexit 0\n")
        (fake / name).chmod(0o755)
    (root / ".venv" / "bin").mkdir(parents=True)
    (root / ".venv" / "bin" / "python").write_text('#!/bin/sh\n[ "$1" = -c ] && echo 0.0\nexit 0\n')
    (root / ".venv" / "bin" / "python").chmod(0o755)
    proc = subprocess.run(["bash", "scripts/setup.sh", *(["--dev"] if dev else [])], cwd=root, capture_output=True,
                          text=True, timeout=60, env=dict(os.environ, PATH=f"{fake}:{os.environ['PATH']}"))
    assert proc.returncode == 0, proc.stderr
    numbered = [x for x in proc.stdout.splitlines() if x.startswith("[")]
    assert [x.split("]")[0] for x in numbered] == [f"[{k}/{steps}" for k in range(1, steps + 1)]
    assert "source .venv/bin/activate" in proc.stdout


@pytest.mark.parametrize("tty", [False, True])  # the plain writer and rich
def test_eval_prints_no_relation_metrics_of_no_occ_as_a_dash(bench, tmp_path, capsys, monkeypatch, tty):
    pred = tmp_path / "p.jsonl"
    assert cli.main(["infer", "--bench", str(bench), "--setting", "som", "--no-progress", "--out", str(pred)]) == 0
    capsys.readouterr()
    if tty:
        monkeypatch.setenv("COLUMNS", "200")  # sends the table through rich
    assert cli.main(["eval", "--gt", str(bench / "test_GT.json"), "--pred", str(pred), "--setting", "som"]) == 0
    out = capsys.readouterr().out
    head = next(x for x in out.splitlines() if "difficulty" in x)
    row = next(x for x in out.splitlines() if "No-Occ" in x)
    cols = [c.strip() for c in head.strip("┃│ ").replace("┃", "│").split("│")]
    cells = dict(zip(cols, (c.strip() for c in row.strip("┃│ ").replace("┃", "│").split("│"))))
    assert [cells[m] for m in ("OP", "OR", "F1_rel")] == ["–"] * 3
    assert cells["SR-F1"] != "–" and float(cells["SR-F1"]) >= 0


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_help_option_has_a_text(command):
    import argparse

    def undocumented(parser, path):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from undocumented(sub, f"{path} {name}")
            elif not isinstance(action, argparse._HelpAction) and not action.help:
                yield f"{path} {'/'.join(action.option_strings) or action.dest}"

    parser = cli.build_parser(only=command)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert list(undocumented(sub.choices[command], command)) == []


def _colours(img) -> set:
    import numpy as np

    return {tuple(int(c) for c in px) for px in np.unique(img.reshape(-1, 3), axis=0)}


@pytest.mark.parametrize("fill", ["target", "remove next", "grey"])  # objects painted in a scheme colour, or not
def test_plan_image_has_one_scheme_a_legend_and_a_visible_target(fill):
    import numpy as np

    from unograsp import drawing
    from unograsp.plan import render_plan

    h, w = 120, 160
    masks = np.zeros((h, w), np.int32)
    masks[20:80, 20:80], masks[30:70, 60:120] = 1, 2  # 2 lies on the target 1
    paint = drawing.LEGEND.get(fill, (128, 128, 128))
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[masks > 0] = paint
    img = render_plan(rgb, masks, 1, [2], [[2, 1]])[:, :, ::-1]  # back to RGB
    assert img.shape[0] > h and img.shape[1] == w  # the legend strip below the image
    legend = _colours(img[h:])
    assert {drawing.TARGET, drawing.REMOVE, drawing.ARROW} <= legend
    view = img[:h]
    assert {drawing.TARGET, drawing.REMOVE} <= _colours(view)
    # the target's outline lies on a dark band: it shows even on an object of the outline's own colour
    ys, xs = np.nonzero(np.all(view == drawing.TARGET, axis=2) & (masks == 1) & (np.abs(
        np.arange(w)[None, :] - 20) <= 3))
    assert ys.size, "no target outline on the target's left edge"
    band = view[ys.min():ys.max() + 1, max(0, xs.min() - 4):xs.max() + 5]
    assert (np.all(band == drawing.HALO, axis=2)).any()


def test_robot_step_image_shares_the_scheme():
    import types

    import numpy as np

    from unograsp import drawing
    from unograsp.robot.draw import step_image

    masks = np.zeros((120, 160), np.int32)
    masks[20:80, 20:80], masks[30:70, 60:120] = 1, 2
    obs = types.SimpleNamespace(rgb=np.full((120, 160, 3), 128, np.uint8), instance_map=masks)
    img = step_image(obs, [2], types.SimpleNamespace(tops=(2,)), 1, "step 0")
    assert img.shape[0] > 120
    assert {drawing.TARGET, drawing.REMOVE, drawing.PREDICTED} <= _colours(img[:120])
    assert {drawing.TARGET, drawing.REMOVE, drawing.PREDICTED} <= _colours(img[120:])  # its legend


# ------------------------------------------------------------------ --restart starts over

needs_gl = pytest.mark.skipif(not __import__("support").gl_ok(), reason="no headless OpenGL for MuJoCo here")


def _run(*argv: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True, env=env,
                          timeout=600)


@needs_gl
def test_generate_refuses_another_configuration_and_restart_starts_over(tmp_path):
    out = tmp_path / "scenes"
    tiny = ["--size", "64x64", "--objects", "2-3", "--views", "top", "--assets", "primitives", "--quiet"]
    assert _run("generate", "--out", str(out), "--scenes", "2", *tiny).returncode == 0
    other = _run("generate", "--out", str(out), "--scenes", "1", "--start", "2", "--seed", "5", *tiny)
    assert other.returncode == 2 and "seed 0 -> 5" in other.stderr and not (out / "scene_000002").exists()
    again = _run("generate", "--out", str(out), "--scenes", "1", "--start", "2", "--seed", "5", "--restart", *tiny)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.glob("scene_*")) == ["scene_000002"]  # the seed-0 scenes are gone
    assert json.loads((out / "scene_000002" / "scene.json").read_text())["meta"]["config"]["seed"] == 5


@needs_gl
def test_robot_run_refuses_other_settings_and_restart_starts_over(tmp_path):
    from support import robot_scenes

    scenes = robot_scenes(tmp_path, n=2, objects="8-10", size="240x180")
    suite = tmp_path / "suite.json"
    assert _run("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", "3").returncode == 0
    out = tmp_path / "run"
    base = ["robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--quiet", "--no-images", "--limit", "1",
            "--out", str(out)]
    assert _run(*base).returncode == 0
    first = (out / "results.json").read_text()
    other = _run(*base, "--mode", "closed")
    assert other.returncode == 2 and "mode" in other.stderr and (out / "results.json").read_text() == first
    again = _run(*base, "--mode", "closed", "--restart")
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "results.json").read_text())["mode"] == "closed"
    assert json.loads((out / "run_config.json").read_text())["identity"]["mode"] == "closed"


@needs_gl
def test_robot_run_identity_holds_truth_overlap_and_seeds_and_restart_clears_seed_folders(tmp_path):
    from support import robot_scenes

    scenes = robot_scenes(tmp_path, n=2, objects="8-10", size="240x180")
    suite = tmp_path / "suite.json"
    assert _run("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", "3",
                "--no-physics").returncode == 0
    out = tmp_path / "run"
    base = ["robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--quiet", "--no-images", "--limit", "1",
            "--out", str(out)]
    assert _run(*base, "--seeds", "2").returncode == 0
    assert (out / "seed1" / "steps").is_dir() and "over_seeds" in json.loads((out / "results.json").read_text())
    for extra, name in ((["--seeds", "2", "--truth", "physics"], "truth"),       # another validating truth
                        (["--seeds", "2", "--min-overlap", "0.05"], "min_overlap"),  # another image truth
                        ([], "seeds")):                                          # one seed where there were two
        other = _run(*base, *extra)
        assert other.returncode == 2 and name in other.stderr, (extra, other.stderr)
    again = _run(*base, "--restart")
    assert again.returncode == 0, again.stderr
    assert not list(out.glob("seed*")) and "over_seeds" not in json.loads((out / "results.json").read_text())
