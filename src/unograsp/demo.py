"""The whole flow on a small generated bench, CPU only, in a few minutes.

generate scenes (MuJoCo) -> build a benchmark -> run the geometric reasoner
(and the oracle as a format check) in both settings -> evaluate with both
protocols -> print the tables and write a small report folder. Every step is
the same subcommand a user would run, called in-process, so the demo also
shows the commands; rerunning the demo resumes where it stopped. The command
is :mod:`unograsp.commands.demo`; here are its tables and the shell lines it shows.
"""

from __future__ import annotations

import shlex
from pathlib import Path

from unograsp.difficulty import LEVELS

SETTINGS = ("som", "nlp")
REASONERS = ("geometric", "oracle")
PROTOCOLS = ("official", "strict")


def command_line(argv: list[str]) -> str:
    """The shell line that reruns a step: ``unograsp`` when it is on PATH, else this Python's ``-m unograsp.cli``."""
    import shutil
    import sys

    prog = "unograsp" if shutil.which("unograsp") else f"{shlex.quote(sys.executable)} -m unograsp.cli"
    return f"{prog} {' '.join(shlex.quote(a) for a in argv)}"


def _ci(ci: list[float] | None) -> str:
    return "" if not ci else f" [{100 * ci[0]:.1f}–{100 * ci[1]:.1f}]"


def summary_table(results: dict[tuple[str, str, str], dict]) -> str:
    """The summary as markdown: SR-F1 per difficulty with its 95 % interval and n, Balanced SR-F1, coverage.

    A line under the table names the groups with fewer than 30 queries: their figures rest on too
    few queries to compare with a full bench's (the intervals say how much).
    """
    lines = ["| reasoner | setting | protocol | No-Occ | Easy | Medium | Hard | Balanced SR-F1 | coverage |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (reasoner, setting, protocol), res in sorted(results.items()):
        groups = res["groups"]
        # An empty group has no SR-F1 (None): small demo splits often lack Hard queries.
        cells = [("—" if groups[g]["SR-F1"] is None else f"{100 * groups[g]['SR-F1']:.1f}")
                 + _ci(groups[g].get("ci95")) + f" (n={groups[g]['n']})" for g in LEVELS]
        cov = res["coverage"]
        lines.append(f"| {reasoner} | {setting} | {protocol} | " + " | ".join(cells)
                     + f" | {100 * res['balanced_sr_f1']:.1f}{_ci(res.get('balanced_sr_f1_ci95'))}"
                     + f" | {cov['scored']}/{cov['gt']} |")
    lines.append("")
    lines.append("Brackets: 95 % bootstrap interval over queries (2,000 resamples, seeded).")
    note = small_note(results)
    if note:
        lines.append(note)
    return "\n".join(lines)


def small_note(results: dict[tuple[str, str, str], dict]) -> str:
    """One sentence naming the groups with fewer than 30 queries (from any result), or '' when none."""
    from unograsp.evaluation.intervals import SMALL_GROUP

    sizes: dict[str, int] = {}
    for res in results.values():
        for g in res.get("small_groups", []):
            sizes[g] = res["groups"][g]["n"]
    if not sizes:
        return ""
    shown = ", ".join(f"{g} (n={n})" for g, n in sizes.items())
    return (f"Fewer than {SMALL_GROUP} queries in {shown}: these figures are not comparable with a full bench's; "
            "read them with their intervals.")


def rich_table(results: dict[tuple[str, str, str], dict]):
    """The summary as a rich table narrow enough for an 80-column log (group sizes and small groups in the caption)."""
    from rich import box
    from rich.table import Table

    groups = LEVELS
    out = Table("reasoner", "setting", "protocol", *groups, "Balanced", "95% CI", "scored", title="SR-F1 %",
                box=box.SIMPLE_HEAD)
    sizes = {}
    for (reasoner, setting, protocol), res in sorted(results.items()):
        g = res["groups"]
        sizes = {k: g[k]["n"] for k in groups}
        cells = ["—" if g[k]["SR-F1"] is None else f"{100 * g[k]['SR-F1']:.1f}" for k in groups]
        cov = res["coverage"]
        ci = res.get("balanced_sr_f1_ci95")
        out.add_row(reasoner, setting, protocol, *cells, f"{100 * res['balanced_sr_f1']:.1f}",
                    "—" if not ci else f"{100 * ci[0]:.0f}–{100 * ci[1]:.0f}", f"{cov['scored']}/{cov['gt']}")
    out.caption = "queries: " + ", ".join(f"{k} {n}" for k, n in sizes.items())
    note = small_note(results)
    if note:
        out.caption += "\n" + note
    return out


def plan_steps(bench: Path, split: str, report: Path, n: int = 3) -> list[list[str]]:
    """The ``plan`` commands that draw the geometric reasoner's plan for a few hard queries, one image each.

    The hardest queries come first, one per image; each command writes
    ``report/plan_{image}_obj{id}.png`` (its ``--image``).
    """
    from unograsp.unobench import UnoBench, layout

    data = UnoBench(bench)
    order = {g: k for k, g in enumerate(reversed(LEVELS))}  # hardest first
    rows = sorted(data.gt(split), key=lambda r: (order.get(r["new_difficulty"], 4), r["image_id"], r["query_object"]))
    seen, steps = set(), []
    for row in rows:
        iid = row["image_id"]
        if iid in seen:
            continue
        seen.add(iid)
        out = report / f"plan_{layout.image_stem(iid)}_obj{row['query_object']}.png"
        steps.append(["plan", "--rgb", str(data.path(layout.IMAGES, iid)),
                      "--depth", str(data.path(layout.DEPTH, iid)),
                      "--masks", str(data.path(layout.ANNOTATIONS, iid)),
                      "--target", str(row["query_object"]), "--image", str(out)])
        if len(steps) == n:
            break
    return steps
