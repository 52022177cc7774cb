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


def summary_table(results: dict[tuple[str, str, str], dict]) -> str:
    """The summary as a markdown table: SR-F1 per difficulty (with n), Balanced SR-F1, coverage."""
    lines = ["| reasoner | setting | protocol | No-Occ | Easy | Medium | Hard | Balanced SR-F1 | coverage |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (reasoner, setting, protocol), res in sorted(results.items()):
        groups = res["groups"]
        # An empty group has no SR-F1 (None): small demo splits often lack Hard queries.
        cells = [("—" if groups[g]["SR-F1"] is None else f"{100 * groups[g]['SR-F1']:.1f}") + f" (n={groups[g]['n']})"
                 for g in LEVELS]
        cov = res["coverage"]
        lines.append(f"| {reasoner} | {setting} | {protocol} | " + " | ".join(cells)
                     + f" | {100 * res['balanced_sr_f1']:.1f} | {cov['scored']}/{cov['gt']} |")
    return "\n".join(lines)


def rich_table(results: dict[tuple[str, str, str], dict]):
    """The summary as a rich table narrow enough for an 80-column log (group sizes in the caption)."""
    from rich import box
    from rich.table import Table

    groups = LEVELS
    out = Table("reasoner", "setting", "protocol", *groups, "Balanced", "scored", title="SR-F1 %",
                box=box.SIMPLE_HEAD)
    sizes = {}
    for (reasoner, setting, protocol), res in sorted(results.items()):
        g = res["groups"]
        sizes = {k: g[k]["n"] for k in groups}
        cells = ["—" if g[k]["SR-F1"] is None else f"{100 * g[k]['SR-F1']:.1f}" for k in groups]
        cov = res["coverage"]
        out.add_row(reasoner, setting, protocol, *cells, f"{100 * res['balanced_sr_f1']:.1f}",
                    f"{cov['scored']}/{cov['gt']}")
    out.caption = "queries: " + ", ".join(f"{k} {n}" for k, n in sizes.items())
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
