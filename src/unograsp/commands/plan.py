"""Plan which objects to remove, in order, to grasp a target in one RGB-D image.

The flags of ``unograsp plan``; what the plan holds, how inputs are checked and when it would
rather ask a person is :mod:`unograsp.plan`'s docstring.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from unograsp.errors import UsageError, writable_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", metavar="DIR",
                   help="a native scene folder (docs/SCENE_FORMAT.md): RGB, depth in its own unit, instance map "
                        "and object names are read from it; with --view")
    p.add_argument("--view", type=int, default=None, help="view id in --scene (default: its first view)")
    p.add_argument("--bench", metavar="BENCH", help="a built bench: the view of --image-id, with its names")
    p.add_argument("--image-id", type=int, default=None, help="image id in --bench")
    p.add_argument("--rgb", help="RGB image (PNG/JPEG), with --depth and --masks (instead of --scene or --bench)")
    p.add_argument("--depth", help="depth: PNG uint16 (times --depth-scale metres) or .npy metres")
    p.add_argument("--masks", help="visible instance-id map: .npy or PNG (0 = background)")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--query", help='what to grasp, e.g. "grasp the red can" or "object 4"')
    target.add_argument("--target", type=int, help="the target's instance id")
    p.add_argument("--camera", help="intrinsics JSON: fx, fy, cx, cy, width, height (MetaGraspNet's "
                   "N_camera_params.json layout)")
    p.add_argument("--names", help='JSON file {"id": "name"} naming the objects (matched against --query); '
                                   "--scene and --bench name them themselves")
    p.add_argument("--reasoner", default="geometric", help="reasoner name (default geometric)")
    p.add_argument("--model", help="model for a model reasoner")
    p.add_argument("--depth-scale", type=float, default=None,
                   help="metres per PNG depth unit for --depth (default 0.001: mm); --scene and --bench know theirs")
    p.add_argument("--image", help="write the plan drawn over the RGB image here (PNG), a legend strip below it")
    p.add_argument("--ask-below", type=float, default=None,
                   help="say the plan would rather ask a person when its confidence is under this "
                        "(default: the reasoner's own, 0.5 for learned)")


def check_options(args: argparse.Namespace) -> None:
    """Options that are wrong whatever the files hold, checked before any file is read."""
    import math

    from unograsp import reasoners
    from unograsp.plan import BENCH_ONLY_REASONERS

    if args.reasoner in BENCH_ONLY_REASONERS:
        raise UsageError(f"--reasoner {args.reasoner}: it reads a benchmark's ground truth, which a new image "
                         "does not have (use `unograsp infer --reasoner oracle` on a bench)")
    if args.reasoner not in reasoners.available():
        raise UsageError(f"unknown reasoner {args.reasoner!r}; choose one of "
                         f"{', '.join(r for r in reasoners.available() if r not in BENCH_ONLY_REASONERS)}")
    if args.ask_below is not None and not (math.isfinite(args.ask_below) and 0 <= args.ask_below <= 1):
        raise UsageError(f"--ask-below {args.ask_below}: must be a probability in [0, 1]")
    _check_source(args)
    if args.depth_scale is not None and not (math.isfinite(args.depth_scale) and args.depth_scale > 0):
        raise UsageError(f"--depth-scale {args.depth_scale}: must be a positive number of metres per PNG unit")
    if args.image:
        from unograsp.runs import check_disjoint

        check_disjoint([("--image", args.image)], [("--rgb", args.rgb), ("--depth", args.depth), ("--masks", args.masks),
                                                   ("--names", args.names), ("--model", args.model),
                                                   ("--scene", args.scene), ("--bench", args.bench),
                                                   ("--camera", args.camera)])
        writable_file(args.image, "--image")
    if args.target is not None and args.target < 1:
        raise UsageError(f"--target {args.target}: instance ids start at 1 (0 is the background)")


def _check_source(args: argparse.Namespace) -> None:
    """Exactly one source of the view: --scene, --bench with --image-id, or --rgb with --depth and --masks."""
    files = [f for f in ("rgb", "depth", "masks") if getattr(args, f)]
    given = [name for name, on in (("--scene", args.scene), ("--bench", args.bench), ("--rgb/--depth/--masks", files))
             if on]
    if len(given) != 1:
        raise UsageError("give one view: --scene DIR [--view V], --bench B --image-id N, or --rgb F --depth F "
                         "--masks F" + (f" (got {' and '.join(given)})" if given else ""))
    if files and len(files) != 3:
        missing = [f"--{f}" for f in ("rgb", "depth", "masks") if not getattr(args, f)]
        raise UsageError(f"--rgb, --depth and --masks go together: {', '.join(missing)} missing")
    if args.bench and args.image_id is None:
        raise UsageError("--bench needs --image-id N (an image id of the bench)")
    if args.view is not None and not args.scene:
        raise UsageError("--view goes with --scene")
    if args.image_id is not None and not args.bench:
        raise UsageError("--image-id goes with --bench")
    if args.depth_scale is not None and not files:
        raise UsageError("--depth-scale is for --depth files; --scene and --bench read their depth's unit themselves")


def _view(args: argparse.Namespace):
    from unograsp.plan import load_inputs
    from unograsp.plan_inputs import PlanView, bench_view, scene_view

    if args.scene:
        return scene_view(args.scene, _first_view(args.scene) if args.view is None else args.view), "--scene"
    if args.bench:
        return bench_view(args.bench, args.image_id), "--bench"
    scale = 0.001 if args.depth_scale is None else args.depth_scale
    rgb, depth, masks = load_inputs(args.rgb, args.depth, args.masks, scale)
    npy = args.depth.lower().endswith(".npy")
    return PlanView(rgb, depth, masks, where=args.rgb, depth_scale=None if npy else scale), "--depth"


def _first_view(scene: str) -> int:
    from unograsp.scene import SceneFormatError, read_scene_info

    try:
        views = read_scene_info(scene).views
    except SceneFormatError as exc:
        raise UsageError(f"--scene {scene}: {exc}") from None
    if not views:
        raise UsageError(f"--scene {scene}: no views")
    return int(views[0]["view_id"])


def run(args: argparse.Namespace) -> int:
    from unograsp.plan import (MIN_TARGET_PIXELS, check_depth, depth_coverage, depth_warning, load_names,
                               make_plan, resolve_target, temper_for_depth)
    from unograsp.plan_inputs import check_depth_units, draw_with_title

    check_options(args)
    view, flag = _view(args)
    rgb, depth, masks = view.rgb, view.depth, view.masks
    from unograsp.plan import load_camera

    camera = load_camera(args.camera, masks.shape)
    ids = [int(i) for i in np.unique(masks) if i > 0]
    if not ids:
        raise UsageError(f"{view.where}: no objects (all background)")
    check_depth_units(depth, masks, view.depth_scale, flag)
    names = load_names(args.names, ids) if args.names else {k: v for k, v in view.names.items() if k in ids}
    target = resolve_target(args.query, args.target, names, ids)
    seen = int(np.count_nonzero(masks == target))
    if seen < MIN_TARGET_PIXELS:
        raise UsageError(f"target {target}: {seen} visible pixel(s) in --masks is too few to judge what lies on it "
                         f"(at least {MIN_TARGET_PIXELS})")
    from unograsp.scene import depth_problem

    why = depth_problem(depth, masks, rgb.shape[:2])
    if why:
        raise UsageError(f"{flag} {args.depth if flag == '--depth' else view.where}: {why}; no plan from this depth")
    check_depth(depth, masks, target, flag)
    warning = depth_warning(depth_coverage(depth, masks, target), target)
    plan = make_plan(rgb, depth, masks, target, names, args.reasoner, args.model, args.rgb, args.ask_below,
                     intrinsics=camera)
    if warning:
        sys.stderr.write(f"unograsp plan: warning: {warning}\n")
    plan = temper_for_depth(plan, warning)
    if plan.get("error") or not plan["parse_ok"]:
        # No answer is not "unobstructed": say so, and print no plan a robot could act on.
        why = plan.get("error") or "its output has no parsable answer"
        sys.stderr.write(f"unograsp plan: no plan: the {args.reasoner} reasoner gave no answer ({why})\n")
        return 1
    if args.image:
        draw_with_title(rgb, masks, plan, args.query, args.image)
        plan["image"] = args.image
    sys.stdout.write(json.dumps(plan, indent=1) + "\n")
    if "confidence" in plan:
        note = (f"it would rather ask a person (below {plan['ask_below']:.2f})" if plan["would_rather_ask"]
                else "it would act")
        sys.stderr.write(f"unograsp plan: confidence {plan['confidence']:.2f}: {note}\n")
    return 0
