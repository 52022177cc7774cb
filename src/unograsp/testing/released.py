"""Run the released UnoBench evaluators as a reference, and compare their printed figures with ours.

The released ``evaluate_som.py`` and ``evaluate_nlp.py`` (github
tev-fbk/UnoGrasp, ``unograsp/evaluation/``) are not part of this project. They
are found, in this order, in the folder named by ``$UNOGRASP_RELEASED_EVAL``
or in a local git mirror of that repository (``$UNOGRASP_RELEASED_MIRROR``,
default ``/work/.mirror/tev-fbk+UnoGrasp/repo``), and run as separate
processes; nothing of theirs is imported or copied here. They need numpy,
scipy and editdistance.

Figures are compared as printed: 4 decimals per group, 3 for Balanced SR-F1,
the sample counts, and for NLP the four coordinate counts of the summary.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

from unograsp.difficulty import NO_OCC

SCRIPTS = {"som": "evaluate_som.py", "nlp": "evaluate_nlp.py"}
_MIRROR = "/work/.mirror/tev-fbk+UnoGrasp/repo"
_IN_REPO = "unograsp/evaluation/"


def find_scripts(dest: Path) -> Path | None:
    """A folder holding both released scripts (copied out of the mirror into ``dest`` if needed), or None."""
    given = os.environ.get("UNOGRASP_RELEASED_EVAL")
    if given:
        folder = Path(given)
        return folder if all((folder / s).is_file() for s in SCRIPTS.values()) else None
    mirror = os.environ.get("UNOGRASP_RELEASED_MIRROR", _MIRROR)
    if not Path(mirror).exists():
        return None
    dest.mkdir(parents=True, exist_ok=True)
    for name in SCRIPTS.values():
        try:
            text = subprocess.run(["git", "-C", mirror, "show", f"HEAD:{_IN_REPO}{name}"], capture_output=True,
                                  check=True, timeout=60).stdout
        except (OSError, subprocess.SubprocessError):
            return None
        (dest / name).write_bytes(text)
    return dest


def why_not_runnable() -> str | None:
    """What the released scripts need that is missing here, or None."""
    missing = [m for m in ("numpy", "scipy", "editdistance") if importlib.util.find_spec(m) is None]
    return f"the released evaluators need {', '.join(missing)}" if missing else None


def command(folder: Path, setting: str, pred: Path, gt: Path, masks: Path | None = None,
            real: bool = False) -> list[str]:
    """The released script's command line for one evaluation."""
    cmd = [sys.executable, str(folder / SCRIPTS[setting]), "--pred_path", str(pred), "--gt_path", str(gt)]
    if setting == "nlp":
        cmd += ["--npz_root", str(masks), "--dataset_type", "real" if real else "synthetic"]
    return cmd


def run(folder: Path, setting: str, pred: Path, gt: Path, masks: Path | None = None,
        real: bool = False) -> dict[str, str]:
    """Run one released script and return its figures (see :func:`released_figures`)."""
    proc = subprocess.run(command(folder, setting, pred, gt, masks, real), capture_output=True, text=True,
                          timeout=3600, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode:
        raise RuntimeError(f"released {setting} evaluator failed: {proc.stderr[-2000:]}")
    return released_figures(proc.stdout)


_NUMBER = r"([-\d.]+)"


def released_figures(stdout: str) -> dict[str, str]:
    """The figures a released script printed, as ``{"Easy SR-P": "0.8269", ...}`` strings."""
    figs: dict[str, str] = {}
    group = None
    for line in stdout.splitlines():
        line = line.strip()
        if m := re.fullmatch(r"=== (.+) ===", line):
            group = m.group(1)
        elif m := re.match(rf"SR: P={_NUMBER}, R={_NUMBER}, F1={_NUMBER} \((\d+) samples\)", line):
            figs.update({f"{group} SR-P": m[1], f"{group} SR-R": m[2], f"{group} SR-F1": m[3], f"{group} n": m[4]})
        elif m := re.match(rf"Occlusion reasoning: P={_NUMBER}, R={_NUMBER}, F1={_NUMBER}", line):
            figs.update({f"{group} OP": m[1], f"{group} OR": m[2], f"{group} F1_rel": m[3]})
        elif m := re.match(rf"MP_NED: {_NUMBER}", line):
            figs[f"{group} MP_NED"] = m[1]
        elif m := re.match(rf"Balanced SR-F1 \(Group-weighted\) = {_NUMBER}", line):
            figs["Balanced SR-F1"] = m[1]
        elif m := re.match(r"Total parsed coordinates : (\d+)", line):
            figs["points parsed"] = m[1]
        elif m := re.match(r"Valid hits \(object_id>0\): (\d+)", line):
            figs["points hits"] = m[1]
        elif m := re.match(r"Miss / empty \(object_id=0\): (\d+)", line):
            figs["points misses"] = m[1]
        elif m := re.match(r"Hit ratio: ([\d.]+)%", line):
            figs["points hit ratio"] = m[1]
    return figs


def our_figures(result: dict) -> dict[str, str]:
    """The same figures from an official :func:`~unograsp.evaluation.evaluate.evaluate` result."""
    figs: dict[str, str] = {}
    for g, row in result["groups"].items():
        if not row["n"]:
            continue  # the released scripts print nothing for an empty group
        figs[f"{g} n"] = str(row["n"])
        names = ("SR-P", "SR-R", "SR-F1", "MP_NED") + (("OP", "OR", "F1_rel") if g != NO_OCC else ())
        for name in names:
            figs[f"{g} {name}"] = f"{row[name]:.4f}"
    figs["Balanced SR-F1"] = f"{result['balanced_sr_f1']:.3f}"
    pts = result.get("points")
    if pts is not None:
        figs["points parsed"] = str(pts["parsed"])
        figs["points hits"] = str(pts["hits"])
        figs["points misses"] = str(pts["misses"])
        figs["points hit ratio"] = f"{100 * pts['hits'] / (pts['parsed'] + 1e-8):.2f}"
    return figs


def differences(ours: dict[str, str], theirs: dict[str, str]) -> list[str]:
    """Lines ``name: ours X, released Y`` for every figure that differs or exists on one side only."""
    return [f"{k}: ours {ours.get(k)}, released {theirs.get(k)}" for k in sorted(set(ours) | set(theirs))
            if ours.get(k) != theirs.get(k)]


def load_module(folder: Path, setting: str):
    """The released script as a module (for per-output comparisons); it imports numpy and scipy."""
    spec = importlib.util.spec_from_file_location(f"released_evaluate_{setting}", folder / SCRIPTS[setting])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
