"""Save example views of generated scenes as PNG (``unograsp visualize``).

For the first ``--n`` complete scenes under ``--scenes`` and each of their
views, three images go to ``--out`` so that a person can check the data by
eye:

- ``{scene}_view{v}_rgb.png``: the RGB image;
- ``{scene}_view{v}_instances.png``: the instance-id map, one colour per id
  (background black);
- ``{scene}_view{v}_amodal_o{id}.png``: one object's amodal mask over the
  dimmed image: its visible part green, its hidden part magenta, the whole
  silhouette outlined. The object is the most hidden one that still shows
  (or ``--object``), so the amodal mask shows more than the visible one.

Only the native scene format, numpy and OpenCV are needed (no MuJoCo). The
images are :mod:`unograsp.sources.synthetic.visualize`'s.
"""

from __future__ import annotations

import argparse
import sys

from unograsp.errors import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes", required=True, help="folder of generated scenes (as written by unograsp generate)")
    p.add_argument("--out", required=True, help="folder for the PNG files (created)")
    p.add_argument("--n", type=int, default=3, help="how many scenes to show, the first by name (default 3)")
    p.add_argument("--object", type=int, default=None,
                   help="object id for the amodal image (default: the most hidden object that still shows)")


def run(args: argparse.Namespace) -> int:
    from unograsp.errors import check_folder
    from unograsp.scene import is_complete, iter_scene_dirs
    from unograsp.sources.synthetic.visualize import save_examples

    root = check_folder(args.scenes, "--scenes")
    if args.n < 1:
        raise UsageError(f"--n {args.n}: must be at least 1")
    dirs = iter_scene_dirs(root)
    if not dirs and is_complete(root):
        dirs = [root]  # one scene folder given directly
    if not dirs:
        raise UsageError(f"--scenes {root}: no complete scene folders (made by unograsp generate)")
    from unograsp.errors import writable_folder

    out = writable_folder(args.out, "--out")
    written, problems = save_examples(dirs[:args.n], out, args.object)
    for p in problems:
        print(f"skipped: {p}", file=sys.stderr)
    print(f"wrote {len(written)} images of {min(args.n, len(dirs))} scenes to {out}")
    return 0 if written and not problems else 1
