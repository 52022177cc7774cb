"""Build a UNOBench-layout benchmark (images, SoM marks, VQA records, GT) from scenes.

The build itself is :func:`unograsp.builder.build.build`.

Example: unograsp build --scenes scenes/ --out bench/ --seed 0 --style ratio_only
Labelled by what the robot's lift must clear (robot-ready scenes):
         unograsp build --scenes robot-scenes/ --out bench/ --truth extraction --workers 2
"""

from __future__ import annotations

import argparse

from unograsp.errors import UsageError, check_folder, require, writable_folder
from unograsp.commands._backend_flag import add_backend_argument, backend_of


def add_arguments(p: argparse.ArgumentParser) -> None:
    from unograsp.traces import STYLES

    p.add_argument("--scenes", required=True, help="folder of scenes (native scene folders, or MetaGraspNet sceneN/)")
    p.add_argument("--out", required=True, help="benchmark folder to write (new, empty, or an earlier build)")
    p.add_argument("--source", default="native", choices=("native", "metagraspnet"), help="scene format")
    p.add_argument("--style", default="ratio_only", choices=STYLES,
                   help="reasoning style of {split}_som.jsonl (every style also gets {split}_som_{style}.jsonl)")
    p.add_argument("--seed", type=int, default=0, help="seed of the splits, question templates and sampling")
    p.add_argument("--split", default="7:1:2", help="train:val:test ratio of scenes (default 7:1:2)")
    p.add_argument("--no-occ-test", type=int, default=None, metavar="N",
                   help="keep N sampled No-Occ test queries (the paper keeps 2000); default all")
    p.add_argument("--min-edge-ratio", type=float, default=0.01, help="drop edges lighter than this (default 0.01)")
    p.add_argument("--min-visible", type=float, default=0.05,
                   help="skip targets whose visible fraction is below this (default 0.05)")
    p.add_argument("--keep-cycles", action="store_true", help="keep cyclic views (their cyclic targets are skipped)")
    p.add_argument("--max-paths", type=int, default=10_000, help="cap on enumerated paths per query")
    from unograsp.builder.extraction import TRUTHS

    p.add_argument("--truth", default="image", choices=TRUTHS,
                   help="what labels the GT: image (the paper's: amodal overlap, default) or extraction (what the "
                        "lift executor must clear, probed in the simulator; robot-ready scenes only)")
    p.add_argument("--no-images", action="store_true", help="write text files only (graphs, records, GT)")
    add_backend_argument(p, "where the workers run")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument("--hf-export", action="store_true",
                   help="also export a Hugging Face datasets copy (Parquet, BENCH/hf/NAME-HASH; needs the datasets extra)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from unograsp.commands import _links_flag

    _links_flag.add_argument(p, "--scenes")


def config_from_args(args: argparse.Namespace):
    """Validate the flags into a BuildConfig; bad values raise UsageError."""
    from unograsp.builder.build import BuildConfig
    from unograsp.builder.splits import parse_ratio

    try:
        ratio = parse_ratio(args.split)
    except ValueError as exc:
        raise UsageError(f"--split: {exc}") from None
    for flag, value in (("--min-edge-ratio", args.min_edge_ratio), ("--min-visible", args.min_visible)):
        if not 0.0 <= value <= 1.0:
            raise UsageError(f"{flag} {value}: must be between 0 and 1")
    if args.no_occ_test is not None and args.no_occ_test < 0:
        raise UsageError(f"--no-occ-test {args.no_occ_test}: must be 0 or more")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be 1 or more")
    if args.max_paths < 1:
        raise UsageError(f"--max-paths {args.max_paths}: must be 1 or more")
    check_folder(args.scenes, "--scenes")
    from unograsp.commands import _links_flag
    from unograsp.runs import check_disjoint

    _links_flag.apply(args, args.scenes)

    check_disjoint([("--out", args.out)], [("--scenes", args.scenes)])
    writable_folder(args.out, "--out", create=False)
    if args.hf_export:  # found missing only after the whole bench was written, otherwise
        require("datasets", "datasets")
    if args.truth == "extraction":  # found missing only in the first worker, otherwise
        require("mujoco", "sim")
    backend = backend_of(args)
    if backend == "ray":
        require("ray", "ray")
    return BuildConfig(scenes=args.scenes, out=args.out, source=args.source, style=args.style, seed=args.seed,
                       split=ratio, no_occ_test=args.no_occ_test, min_edge_ratio=args.min_edge_ratio,
                       min_visible=args.min_visible, keep_cycles=args.keep_cycles, max_paths=args.max_paths,
                       images=not args.no_images, backend=backend, workers=args.workers,
                       hf_export=args.hf_export, truth=args.truth)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from unograsp.builder import build

    cfg = config_from_args(args)
    console = Console(stderr=True)
    scene_truth = None
    if cfg.truth == "extraction":
        from unograsp.robot.labels import SceneTruth as scene_truth
    build.print_summary(build.build(cfg, console=None if args.quiet else console, scene_truth=scene_truth),
                        cfg, console)
    return 0
