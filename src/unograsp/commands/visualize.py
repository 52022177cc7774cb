"""Save example views of generated scenes as PNG (``unograsp visualize``).

The flags of ``unograsp visualize``; which images are written, and why, is
:mod:`unograsp.sources.synthetic.visualize`'s docstring.
"""

from __future__ import annotations

import argparse
import sys

from unograsp.commands import _links_flag as links_flag
from unograsp.errors import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes", required=True, help="folder of generated scenes (as written by unograsp generate)")
    p.add_argument("--out", required=True, help="folder for the PNG files (created)")
    p.add_argument("--n", type=int, default=3, help="how many scenes to show, the first by name (default 3)")
    p.add_argument("--object", type=int, default=None,
                   help="object id for the amodal image (default: the most hidden object that still shows)")
    links_flag.add_argument(p, "--scenes")


def run(args: argparse.Namespace) -> int:
    from unograsp.errors import check_folder
    from unograsp.scene import is_complete, iter_scene_dirs
    from unograsp.sources.synthetic.visualize import save_examples

    root = check_folder(args.scenes, "--scenes")
    links_flag.apply(args, root)
    if args.n < 1:
        raise UsageError(f"--n {args.n}: must be at least 1")
    dirs = iter_scene_dirs(root)
    if not dirs and is_complete(root):
        dirs = [root]  # one scene folder given directly
    if not dirs:
        raise UsageError(f"--scenes {root}: no complete scene folders (made by unograsp generate)")
    from unograsp.errors import writable_folder
    from unograsp.runs import check_disjoint

    check_disjoint([("--out", args.out)], [("--scenes", root)])
    out = writable_folder(args.out, "--out")
    written, problems = save_examples(dirs[:args.n], out, args.object)
    for p in problems:
        print(f"skipped: {p}", file=sys.stderr)
    print(f"wrote {len(written)} images of {min(args.n, len(dirs))} scenes to {out}")
    return 0 if written and not problems else 1
