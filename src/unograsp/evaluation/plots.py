"""The report's charts: reliability, coverage/accuracy, per-difficulty SR-F1 with intervals, robot success.

Each chart is written twice, as PNG (to look at) and SVG (to print or edit),
through the atomic writers, and its two file names are returned so the
report can link them from index.html and the markdown. matplotlib (the
``plots`` extra) is imported inside :func:`figure` only, with the Agg
backend, so nothing here needs a display; the binning and the series are
pure functions tested by hand.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from unograsp.difficulty import LEVELS as GROUPS

RELIABILITY_BINS = 10
# One colour per run, readable on white and for the common colour-vision deficiencies (Okabe-Ito).
COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")
# Lines of runs that agree lie on top of each other: a dash pattern per run keeps each one visible.
DASHES = ("-", "--", ":", "-.")


def _nonnegative(lo: list[float], hi: list[float]) -> list[list[float]]:
    """Error-bar lengths, never below 0: an interval and its mean, summed in another order, can differ by 1e-16."""
    return [[max(0.0, v) for v in lo], [max(0.0, v) for v in hi]]


def _bar_legend(ax, n: int) -> None:
    """The legend in a band above the bars (headroom from the y limit), never over a bar."""
    ax.set_ylim(0, 100 + 12 * ((n + 2) // 3))
    ax.set_yticks(range(0, 101, 20))
    ax.legend(loc="upper center", ncol=min(n, 3), fontsize=8, frameon=False)


def reliability_bins(conf: Sequence[float], correct: Sequence[float], bins: int = RELIABILITY_BINS) -> list[dict]:
    """Equal-width confidence bins: per non-empty bin its edges, count, mean confidence and accuracy.

    A confidence of exactly 1 falls in the last bin, as in
    :func:`unograsp.evaluation.confidence.ece`.
    """
    import numpy as np

    p, y = np.asarray(conf, float), np.asarray(correct, float)
    idx = np.minimum((p * bins).astype(int), bins - 1)
    out = []
    for b in range(bins):
        sel = idx == b
        n = int(sel.sum())
        if n:
            out.append({"lo": b / bins, "hi": (b + 1) / bins, "n": n,
                        "confidence": float(p[sel].mean()), "accuracy": float(y[sel].mean())})
    return out


def figure(width: float = 6.4, height: float = 4.2):
    """A new matplotlib figure and axes on the Agg backend (no display needed)."""
    from unograsp.errors import require

    matplotlib = require("matplotlib", "plots")
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, height), dpi=110)
    return fig, ax


def save(fig, out_dir: Path, stem: str) -> list[str]:
    """Write ``stem.png`` and ``stem.svg`` into ``out_dir`` (each whole or not at all); returns their names."""
    import matplotlib.pyplot as plt

    from unograsp.runs import write_bytes_atomic

    names = []
    fig.tight_layout()
    for ext in ("png", "svg"):
        buf = io.BytesIO()
        # A fixed date and no tool version in the SVG: the same data gives the same bytes.
        meta = {"Date": None} if ext == "svg" else {}
        fig.savefig(buf, format=ext, metadata=meta)
        write_bytes_atomic(out_dir / f"{stem}.{ext}", buf.getvalue())
        names.append(f"{stem}.{ext}")
    plt.close(fig)
    return names


def reliability_chart(series: list[tuple[str, Sequence[float], Sequence[float]]], out_dir: Path,
                      stem: str = "reliability") -> list[str]:
    """Accuracy against confidence per bin, one line per run, beside the diagonal of perfect calibration.

    Args:
        series: ``(label, confidences, correct)`` per run (correct: 1 when the answer was the GT's top set).
    """
    from unograsp.evaluation.confidence import ece

    fig, ax = figure()
    ax.plot([0, 1], [0, 1], color="#999999", linestyle="--", linewidth=1, label="perfectly calibrated")
    for k, (label, conf, correct) in enumerate(series):
        rows = reliability_bins(conf, correct)
        xs, ys = [r["confidence"] for r in rows], [r["accuracy"] for r in rows]
        sizes = [20 + 180 * r["n"] / max(len(conf), 1) for r in rows]
        colour = COLOURS[k % len(COLOURS)]
        ax.plot(xs, ys, color=colour, linewidth=1.5, linestyle=DASHES[k % len(DASHES)],
                label=f"{label} (ECE {100 * ece(conf, correct):.1f}, n {len(conf)})")
        ax.scatter(xs, ys, s=sizes, color=colour, zorder=3)
    ax.set(xlim=(0, 1.02), ylim=(0, 1.02), xlabel="confidence (bin mean)", ylabel="accuracy (answer = GT top set)",
           title="Reliability of answer confidences (marker area: share of queries)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, out_dir, stem)


def coverage_chart(series: list[tuple[str, list[dict]]], out_dir: Path, stem: str = "coverage") -> list[str]:
    """Accuracy of the most confident share of answers against that share, one line per run.

    Args:
        series: ``(label, curve)`` per run, the curve of
            :func:`unograsp.evaluation.confidence.coverage_curve`.
    """
    fig, ax = figure()
    for k, (label, curve) in enumerate(series):
        pts = [c for c in curve if c["accuracy"] is not None]
        ax.plot([100 * c["coverage"] for c in pts], [100 * c["accuracy"] for c in pts], marker="o",
                color=COLOURS[k % len(COLOURS)], linestyle=DASHES[k % len(DASHES)], label=label)
    ax.set(xlim=(0, 102), ylim=(0, 102), xlabel="coverage: share of queries answered, most confident first (%)",
           ylabel="accuracy of the answered (%)", title="Coverage and accuracy")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, out_dir, stem)


def difficulty_chart(series: list[tuple[str, dict[str, Any]]], out_dir: Path, stem: str = "difficulty") -> list[str]:
    """SR-F1 per difficulty with 95 % intervals, runs side by side; n under each group.

    Args:
        series: ``(label, result)`` per run, ``result`` as :func:`~unograsp.evaluation.evaluate.evaluate`
            returns it (``groups[g]`` with ``SR-F1``, ``ci95`` and ``n``; ``balanced_sr_f1``).
    """
    import numpy as np

    fig, ax = figure(7.2, 4.2)
    names = [*GROUPS, "Balanced"]
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(names))
    for k, (label, res) in enumerate(series):
        vals, lo, hi = [], [], []
        for g in GROUPS:
            v, ci = res["groups"][g]["SR-F1"], res["groups"][g].get("ci95")
            vals.append(np.nan if v is None else 100 * v)
            lo.append(0 if v is None or not ci else 100 * (v - ci[0]))
            hi.append(0 if v is None or not ci else 100 * (ci[1] - v))
        b, bci = res["balanced_sr_f1"], res.get("balanced_sr_f1_ci95")
        vals.append(100 * b)
        lo.append(0 if not bci else 100 * (b - bci[0]))
        hi.append(0 if not bci else 100 * (bci[1] - b))
        ax.bar(x - 0.4 + width * (k + 0.5), vals, width, yerr=_nonnegative(lo, hi), capsize=3,
               color=COLOURS[k % len(COLOURS)], label=label, error_kw={"linewidth": 1})
    sizes = series[0][1]["groups"] if series else {}
    ax.set_xticks(x, [f"{g}\nn={sizes[g]['n']}" if g in sizes else g for g in names])
    ax.set(ylabel="SR-F1 (%)", title="SR-F1 per difficulty, 95 % bootstrap intervals over queries")
    _bar_legend(ax, len(series))
    ax.grid(axis="y", alpha=0.3)
    return save(fig, out_dir, stem)


def rate_chart(series: list[tuple[str, list[tuple[str, int, int]]]], out_dir: Path, stem: str, title: str,
               xlabel: str) -> list[str]:
    """Success rates per category with 95 % Wilson intervals, runs side by side.

    Args:
        series: ``(label, [(category, successes, trials), ...])`` per run; every run lists
            the same categories in the same order.
    """
    import numpy as np

    from unograsp.evaluation.intervals import wilson

    fig, ax = figure(7.2, 4.0)
    cats = [c for c, _, _ in series[0][1]] if series else []
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(cats))
    for k, (label, rows) in enumerate(series):
        vals, lo, hi = [], [], []
        for _, s, n in rows:
            r = s / n if n else np.nan
            ci = wilson(s, n)
            vals.append(100 * r)
            lo.append(0 if ci is None else 100 * (r - ci[0]))
            hi.append(0 if ci is None else 100 * (ci[1] - r))
        ax.bar(x - 0.4 + width * (k + 0.5), vals, width, yerr=_nonnegative(lo, hi), capsize=3,
               color=COLOURS[k % len(COLOURS)], label=label, error_kw={"linewidth": 1})
    trials = series[0][1] if series else []
    ax.set_xticks(x, [f"{c}\nn={n}" for c, _, n in trials])
    ax.set(ylabel="success (%)", xlabel=xlabel, title=title)
    _bar_legend(ax, len(series))
    ax.grid(axis="y", alpha=0.3)
    return save(fig, out_dir, stem)
