"""Episode results -> results.json and the paper's table (reasoner x level success), with the peers' metrics.

Success figures are fractions. Levels come from the removals the target
actually needed at the start under the truth that validated (``level`` of
each episode, :func:`unograsp.robot.observe.removal_level`); the suite's own
(the builder's) levels are kept beside them as ``suite_levels``. Beside the
levels: per-step validity, grasp success rate, percent cleared (closed
mode), extra and out-of-order removals and drops per episode, disturbance
of the other objects (mean and p90, mm, and their count ``n``, over the
executions in which the hand moved: :attr:`Outcome.hand_moved`; a refused
lift or a grasp that found no candidate is not averaged in as 0), what failed each failed episode (``failures``), and the time
per step split into build, render, truth, reason (the planning time),
execute, reset and settle (wall), and ``truth_cpu``: the truths' CPU
seconds per step (their probes included), the truth's cost apart. With ``--defer-below`` (``defer_below`` in
results.json): each reasoner's deferrals (count, share of its steps,
episodes with one) and, beside the success with the operator's help
(the level figures), ``unaided``: the same levels with every episode that
deferred a step counted as failed; ``gives_confidence`` false says a
reasoner gave no confidence and so never deferred. Step validity is over
the steps the reasoner answered itself (deferred ones are neither valid nor
invalid). ``--seeds K`` runs combine with
:func:`combine_seeds`: the mean over seeds and a 95 % interval (Student t).
"""

from __future__ import annotations

import math

import numpy as np

from unograsp.difficulty import LEVELS as ALL_LEVELS

LEVELS = ALL_LEVELS[1:]  # a robot scenario's target is obstructed: Easy, Medium, Hard
TIMES = ("build", "render", "truth", "reason", "execute", "reset", "settle")
# Two-sided 95 % Student t quantiles for 1..10 degrees of freedom (then the normal's 1.96 is within 5 %).
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def _frac(a: float, b: float) -> float | None:
    return round(a / b, 4) if b else None


def _succeeded(e: dict) -> bool:
    return bool(e["result"]["success"])


def _unaided(e: dict) -> bool:
    """Succeeded without deferring a step to the operator."""
    return bool(e["result"]["success"]) and not e["result"].get("deferrals", 0)


def wilson(k: int, n: int, z: float = 1.96) -> list[float] | None:
    """The Wilson score 95 % interval [lo, hi] of a success fraction k / n (inside [0, 1]; None for n = 0)."""
    if n <= 0:
        return None
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [round(max(0.0, mid - half), 4), round(min(1.0, mid + half), 4)]


BOOTSTRAP = 2000  # resamples of the scenarios for the Average's interval (seeded: the same rows, the same bounds)


def _macro(levels: np.ndarray, won: np.ndarray, names: list[str]) -> float | None:
    fr = [float(won[levels == lvl].mean()) for lvl in names if (levels == lvl).any()]
    return float(np.mean(fr)) if fr else None


def bootstrap_average(levels: list[str], won: list[bool], groups: list | None = None) -> list[float] | None:
    """The 95 % percentile interval of the mean over levels of the level success, resampling the scenarios
    (``groups``: a scenario's key, so the seeds of one scenario are drawn together), inside [0, 1]."""
    if not levels:
        return None
    lv, wn = np.asarray(levels), np.asarray(won, dtype=float)
    keys = list(dict.fromkeys(groups if groups is not None else range(len(levels))))
    index = {k: [i for i, g in enumerate(groups if groups is not None else range(len(levels))) if g == k]
             for k in keys}
    names = sorted(set(levels))
    rng = np.random.default_rng(0)
    stats = []
    for _ in range(BOOTSTRAP):
        pick = [i for k in rng.integers(0, len(keys), len(keys)) for i in index[keys[k]]]
        m = _macro(lv[pick], wn[pick], names)
        if m is not None:
            stats.append(m)
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return [round(max(0.0, float(lo)), 4), round(min(1.0, float(hi)), 4)]


def _levels(rows: list[dict], level_of, won=_succeeded) -> dict:
    entry, fracs = {}, []
    for lvl in ALL_LEVELS:
        sel = [e for e in rows if level_of(e) == lvl]
        k = sum(won(e) for e in sel)
        s = _frac(k, len(sel))
        if lvl == "No-Occ" and not sel:
            continue  # a column only when the truth found free targets
        entry[lvl] = {"n": len(sel), "success": s, "ci95": wilson(k, len(sel))}
        if s is not None:
            fracs.append(s)
    entry["Average"] = {"n": len(rows), "success": round(float(np.mean(fracs)), 4) if fracs else None,
                        "ci95": bootstrap_average([level_of(e) for e in rows], [won(e) for e in rows],
                                                  [e.get("scenario") for e in rows])}
    return entry


def mcnemar(a: list[bool], b: list[bool]) -> dict:
    """A paired comparison of two reasoners on the same scenarios: the discordant counts and the exact
    two-sided McNemar p-value (a binomial test on the scenarios where exactly one succeeded)."""
    only_a = sum(x and not y for x, y in zip(a, b))
    only_b = sum(y and not x for x, y in zip(a, b))
    n = only_a + only_b
    k = min(only_a, only_b)
    p = min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n) if n else 1.0
    return {"n": len(a), "both": sum(x and y for x, y in zip(a, b)), "only_first": only_a, "only_second": only_b,
            "neither": sum(not x and not y for x, y in zip(a, b)), "p": round(p, 4)}


def paired(episodes: list[dict]) -> list[dict]:
    """Every pair of reasoners compared on the scenarios both ran (:func:`mcnemar`), in name order."""
    names = sorted({e["reasoner"] for e in episodes})
    won = {(e["reasoner"], e["scenario"]): _succeeded(e) for e in episodes}
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            common = sorted({s for (r, s) in won if r == a} & {s for (r, s) in won if r == b})
            out.append({"first": a, "second": b,
                        **mcnemar([won[(a, s)] for s in common], [won[(b, s)] for s in common])})
    return out


def aggregate(episodes: list[dict], mode: str, executor: str, seed: int, n_scenarios: int, **meta) -> dict:
    """``episodes``: rows {"scenario", "difficulty", "reasoner", "result": EpisodeResult.to_dict()}.

    ``meta`` (robot, arm, truth, min_overlap, ...) is recorded as given.
    """
    names = sorted({e["reasoner"] for e in episodes})
    out = {"mode": mode, "executor": executor, "seed": seed, "scenarios": n_scenarios, **meta, "reasoners": {}}
    for name in names:
        rows = [e for e in episodes if e["reasoner"] == name]
        res = [e["result"] for e in rows]
        entry = _levels(rows, lambda e: e["result"].get("level") or e["difficulty"])
        entry["suite_levels"] = _levels(rows, lambda e: e["difficulty"])
        steps = sum(r["steps"] for r in res)
        grasps = sum(r["grasps"] for r in res)
        dist = [d for r in res for d in r["disturbance_mm"]]
        deferred = sum(r.get("deferrals", 0) for r in res)
        entry["step_validity"] = _frac(sum(r["valid_steps"] for r in res), steps - deferred)
        if "defer_below" in meta:
            entry["unaided"] = _levels(rows, lambda e: e["result"].get("level") or e["difficulty"], won=_unaided)
            entry["deferrals"] = {"count": deferred, "per_step": _frac(deferred, steps),
                                  "episodes": sum(bool(r.get("deferrals", 0)) for r in res),
                                  "gives_confidence": any(r.get("confident_steps", 0) for r in res)}
        entry["grasp_success"] = _frac(sum(r["grasp_successes"] for r in res), grasps)
        cleared = [r["cleared"] for r in res if r.get("cleared") is not None]
        entry["cleared"] = round(float(np.mean(cleared)), 4) if cleared else None
        declutter = [r["declutter_rate"] for r in res if r.get("declutter_rate") is not None]
        entry["declutter_rate"] = round(float(np.mean(declutter)), 4) if declutter else None
        for k in ("extra_removals", "out_of_order", "dropped"):
            entry[k] = _frac(sum(r.get(k, 0) for r in res), len(rows))
        fails: dict[str, int] = {}
        for r in res:
            if not r["success"]:
                key = r.get("failure") or "other"
                fails[key] = fails.get(key, 0) + 1
        entry["failures"] = dict(sorted(fails.items()))
        entry["disturbance_mm"] = {"mean": round(float(np.mean(dist)), 3) if dist else None,
                                   "p90": round(float(np.percentile(dist, 90)), 3) if dist else None, "n": len(dist)}
        split = {k: sum(r.get("seconds", {}).get(k, 0.0) for r in res) for k in TIMES}
        entry["seconds_per_step"] = ({k: round(v / steps, 4) for k, v in split.items()}
                                     | {"total": round(sum(split.values()) / steps, 4)}) if steps else None
        truth_cpu = [r.get("seconds", {}).get("truth_cpu") for r in res]
        if entry["seconds_per_step"] is not None and all(x is not None for x in truth_cpu):
            entry["seconds_per_step"]["truth_cpu"] = round(sum(truth_cpu) / steps, 4)  # CPU, apart from the wall
        reason = [x for r in res for x in r.get("seconds", {}).get("planning", [])]
        if entry["seconds_per_step"] is not None and reason:  # the planning time of a step: mean and p90
            entry["seconds_per_step"]["planning"] = {"mean": round(float(np.mean(reason)), 4),
                                                     "p90": round(float(np.percentile(reason, 90)), 4)}
        out["reasoners"][name] = entry
    out["paired"] = paired(episodes)
    return out


# The figures combined over seeds: (path in a reasoner's entry).
SEED_FIGURES = {"Average": ("Average", "success"), "Easy": ("Easy", "success"), "Medium": ("Medium", "success"),
                "Hard": ("Hard", "success"), "step_validity": ("step_validity",),
                "grasp_success": ("grasp_success",), "cleared": ("cleared",),
                "disturbance_mean_mm": ("disturbance_mm", "mean")}
# Beside them when the run could defer (defer_below > 0).
DEFER_FIGURES = {"Average_unaided": ("unaided", "Average", "success"), "deferred_per_step": ("deferrals", "per_step")}


def _figures(results: dict) -> dict:
    return SEED_FIGURES | DEFER_FIGURES if results.get("defer_below") else SEED_FIGURES


def interval(values: list[float], bounds: tuple[float, float] | None = None) -> dict:
    """Mean, the half-width of its two-sided 95 % Student t interval and the interval [lo, hi] clipped to
    ``bounds`` (None for fewer than 2 values)."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return {"mean": None, "ci95": None, "n": 0}
    mean = float(np.mean(v))
    if len(v) < 2:
        return {"mean": round(mean, 4), "ci95": None, "n": len(v)}
    t = _T95[len(v) - 2] if len(v) - 1 <= len(_T95) else 1.96
    half = t * float(np.std(v, ddof=1)) / math.sqrt(len(v))
    lo, hi = mean - half, mean + half
    if bounds is not None:  # a fraction's interval never leaves [0, 1]
        lo, hi = max(bounds[0], lo), min(bounds[1], hi)
    return {"mean": round(mean, 4), "ci95": round(half, 4), "lo": round(lo, 4), "hi": round(hi, 4), "n": len(v)}


def combine_seeds(per_seed: list[dict]) -> dict:
    """The results of one run per seed -> {"seeds": [...], "reasoners": {name: {figure: interval}}}."""
    first = per_seed[0]
    out = {k: v for k, v in first.items() if k not in ("reasoners", "seed")}
    out["seeds"] = [r["seed"] for r in per_seed]
    out["reasoners"] = {}
    for name in first["reasoners"]:
        fig = {}
        for label, path in _figures(first).items():
            vals = []
            for r in per_seed:
                x = r["reasoners"].get(name)
                for p in path:
                    x = x.get(p) if isinstance(x, dict) else None
                vals.append(x)
            fig[label] = interval(vals, None if label.endswith("_mm") else (0.0, 1.0))
        out["reasoners"][name] = fig
    return out


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f}"


def _num(x, fmt: str = "{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def _fails(f: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in f.items()) or "-"


def _cell(x: dict | None) -> str:
    """A level's success: "% [lo-hi] n" (the 95 % interval over scenarios), "-" without episodes."""
    if not x or x.get("success") is None:
        return "-"
    ci = x.get("ci95")
    return _pct(x["success"]) + (f" [{_pct(ci[0])}-{_pct(ci[1])}]" if ci else "") + f" n{x['n']}"


def table_rows(results: dict, by: str | None = None) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the paper's table plus the extra columns; ``by="suite_levels"``: the levels of the
    suite (the builder's) instead of the removals needed under the validating truth."""
    def levels_of(e: dict) -> dict:
        return e.get(by) or {} if by else e

    levels = [lvl for lvl in ALL_LEVELS if any(lvl in levels_of(e) for e in results["reasoners"].values())]
    defer = bool(results.get("defer_below"))  # the deferral columns only where a run could defer
    head = ["reasoner", *levels, "Average", *(("Average unaided", "deferred steps %") if defer else ()),
            "step valid %", "grasp %", "cleared %", "declutter %", "extra", "out of order",
            "dropped", "disturb. mean / p90 mm (n)", "s/step (reason; planning p90)", "failures"]
    rows = []
    for name, e in results["reasoners"].items():
        d = e["disturbance_mm"]
        t = e["seconds_per_step"] or {}
        plan = t.get("planning") or {}
        cells = []
        if defer:
            f = e.get("deferrals") or {}
            cells = [_pct((e.get("unaided") or {}).get("Average", {}).get("success")),
                     f"{_pct(f.get('per_step'))} ({f.get('count', 0)})" if f.get("gives_confidence")
                     else "never (no confidence)"]
        lv = levels_of(e)
        rows.append([name, *(_cell(lv.get(lvl)) for lvl in (*levels, "Average")), *cells,
                     _pct(e["step_validity"]), _pct(e["grasp_success"]), _pct(e.get("cleared")),
                     _pct(e.get("declutter_rate")),
                     _num(e["extra_removals"]), _num(e.get("out_of_order")), _num(e.get("dropped")),
                     f"{_num(d['mean'], '{:.1f}')} / {_num(d['p90'], '{:.1f}')}"
                     + (f" ({d['n']})" if "n" in d else ""),
                     f"{_num(t.get('total'))} ({_num(t.get('reason'))}; {_num(plan.get('p90'))})",
                     _fails(e.get("failures", {}))])
    return head, rows


def paired_lines(results: dict) -> list[str]:
    """The paired comparison of every two reasoners (McNemar) as markdown lines."""
    pairs = results.get("paired") or []
    if not pairs:
        return []
    lines = ["", "Paired comparison on the same scenarios (exact McNemar test on the scenarios where exactly one "
             "succeeded)", "", "| first | second | n | both | only first | only second | neither | p |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {p['first']} | {p['second']} | {p['n']} | {p['both']} | {p['only_first']} | {p['only_second']} "
              f"| {p['neither']} | {p['p']:.3f} |" for p in pairs]
    return lines


def seed_rows(combined: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the over-seeds table: mean ± 95 % half-width, in %."""
    figures = list(_figures(combined))
    head = ["reasoner", *figures]
    rows = []
    for name, fig in combined["reasoners"].items():
        cells = []
        for label in figures:  # in the header's order (results.json stores its keys sorted)
            v = fig[label]
            scale = 1.0 if label.endswith("_mm") else 100.0
            if v["mean"] is None:
                cells.append("-")
            elif v["ci95"] is None:
                cells.append(f"{scale * v['mean']:.1f}")
            else:
                cells.append(f"{scale * v['mean']:.1f} [{scale * v['lo']:.1f}, {scale * v['hi']:.1f}]")
        rows.append([name, *cells])
    return head, rows


def _title(results: dict) -> str:
    extra = ", ".join(f"{k} {results[k]}" for k in ("robot", "arm", "truth", "min_overlap") if k in results)
    if results.get("defer_below"):
        extra += f", defer below {results['defer_below']} (success with the operator's help; unaided: an episode " \
                 "that deferred counts as failed)"
    return (f"Robot, {results['mode']} mode, {results['executor']} executor, {results['scenarios']} scenarios"
            + (f" ({extra})" if extra else ""))


DISTURBANCE_NOTE = ("Disturbance: the largest displacement of any other object after settling (mm), over the n "
                     "executions in which the hand moved; a refused (pinned) lift, a grasp with no candidate and one "
                     "the arm could not plan moved nothing and are not counted.")


def markdown_table(results: dict) -> str:
    lines = []
    for by, what in ((None, "by removals needed under the validating truth"), ("suite_levels", "by the suite's levels")):
        head, rows = table_rows(results, by)
        lines += [_title(results) + f"; success % {what} (95 % interval over scenarios: Wilson per level, "
                  "bootstrap for the average; n episodes)", "", "| " + " | ".join(head) + " |",
                  "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows] + [""]
    lines += [DISTURBANCE_NOTE]
    lines += paired_lines(results)
    if "over_seeds" in results:
        head, rows = seed_rows(results["over_seeds"])
        lines += ["", f"Over seeds {results['over_seeds']['seeds']} (mean [95 % interval], %; disturbance mm)", "",
                  "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def print_table(results: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    head, rows = table_rows(results)
    t = Table(title=_title(results) + " (%)")
    for h in head:
        t.add_column(h, justify="left" if h in ("reasoner", "failures") else "right")
    for r in rows:
        t.add_row(*r)
    console = Console(stderr=True, width=220)
    console.print(t)
    console.print(DISTURBANCE_NOTE)
    for p in results.get("paired") or []:
        console.print(f"paired: {p['first']} vs {p['second']} on {p['n']} scenarios: only {p['first']} "
                      f"{p['only_first']}, only {p['second']} {p['only_second']}, McNemar p = {p['p']:.3f}")
