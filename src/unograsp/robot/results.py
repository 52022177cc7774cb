"""Episode results -> results.json and the paper's table (reasoner x Easy/Medium/Hard/Average success).

Success figures are fractions. Beside them: per-step validity, grasp success
rate, extra removals per episode, disturbance of the other objects (mean and
p90, mm, over executed steps) and seconds per step (the only timing key).
"""

from __future__ import annotations

import numpy as np

LEVELS = ("Easy", "Medium", "Hard")


def _frac(a: float, b: float) -> float | None:
    return round(a / b, 4) if b else None


def aggregate(episodes: list[dict], mode: str, executor: str, seed: int, n_scenarios: int) -> dict:
    """``episodes``: rows {"scenario", "difficulty", "reasoner", "result": EpisodeResult.to_dict()}."""
    names = sorted({e["reasoner"] for e in episodes})
    out = {"mode": mode, "executor": executor, "seed": seed, "scenarios": n_scenarios, "reasoners": {}}
    for name in names:
        rows = [e for e in episodes if e["reasoner"] == name]
        entry: dict = {}
        fracs = []
        for lvl in LEVELS:
            sel = [e for e in rows if e["difficulty"] == lvl]
            s = _frac(sum(e["result"]["success"] for e in sel), len(sel))
            entry[lvl] = {"n": len(sel), "success": s}
            if s is not None:
                fracs.append(s)
        entry["Average"] = {"n": len(rows), "success": round(float(np.mean(fracs)), 4) if fracs else None}
        steps = sum(e["result"]["steps"] for e in rows)
        grasps = sum(e["result"]["grasps"] for e in rows)
        dist = [d for e in rows for d in e["result"]["disturbance_mm"]]
        entry["step_validity"] = _frac(sum(e["result"]["valid_steps"] for e in rows), steps)
        entry["grasp_success"] = _frac(sum(e["result"]["grasp_successes"] for e in rows), grasps)
        entry["extra_removals"] = _frac(sum(e["result"]["extra_removals"] for e in rows), len(rows))
        entry["disturbance_mm"] = {"mean": round(float(np.mean(dist)), 3) if dist else None,
                                   "p90": round(float(np.percentile(dist, 90)), 3) if dist else None}
        secs = sum(e["result"]["seconds_reason"] + e["result"]["seconds_sim"] for e in rows)
        entry["seconds_per_step"] = round(secs / steps, 4) if steps else None
        out["reasoners"][name] = entry
    return out


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f}"


def table_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the paper's table plus the extra columns."""
    head = ["reasoner", "Easy", "Medium", "Hard", "Average", "step valid %", "grasp %", "extra removals",
            "disturb. mean mm", "disturb. p90 mm", "s/step"]
    rows = []
    for name, e in results["reasoners"].items():
        d = e["disturbance_mm"]
        rows.append([name, *(_pct(e[lvl]["success"]) for lvl in (*LEVELS, "Average")), _pct(e["step_validity"]),
                     _pct(e["grasp_success"]), "-" if e["extra_removals"] is None else f"{e['extra_removals']:.2f}",
                     "-" if d["mean"] is None else f"{d['mean']:.1f}", "-" if d["p90"] is None else f"{d['p90']:.1f}",
                     "-" if e["seconds_per_step"] is None else f"{e['seconds_per_step']:.2f}"])
    return head, rows


def markdown_table(results: dict) -> str:
    head, rows = table_rows(results)
    lines = [f"Robot, {results['mode']} mode, {results['executor']} executor, {results['scenarios']} scenarios "
             f"(success %, Easy/Medium/Hard/Average)", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def print_table(results: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    head, rows = table_rows(results)
    t = Table(title=f"robot: {results['mode']} mode, {results['executor']}, {results['scenarios']} scenarios (%)")
    for h in head:
        t.add_column(h, justify="left" if h == "reasoner" else "right")
    for r in rows:
        t.add_row(*r)
    Console(stderr=True, width=150).print(t)
