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
    p.add_argument("--rgb", required=True, help="RGB image (PNG/JPEG)")
    p.add_argument("--depth", required=True, help="depth: PNG uint16 (times --depth-scale metres) or .npy metres")
    p.add_argument("--masks", required=True, help="visible instance-id map: .npy or PNG (0 = background)")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--query", help='what to grasp, e.g. "grasp the red can" or "object 4"')
    target.add_argument("--target", type=int, help="the target's instance id")
    p.add_argument("--camera", help="intrinsics JSON: fx, fy, cx, cy, width, height (MetaGraspNet's "
                   "N_camera_params.json layout)")
    p.add_argument("--names", help='JSON file {"id": "name"} naming the objects (matched against --query)')
    p.add_argument("--reasoner", default="geometric", help="reasoner name (default geometric)")
    p.add_argument("--model", help="model for a model reasoner")
    p.add_argument("--depth-scale", type=float, default=0.001, help="metres per PNG depth unit (default 0.001: mm)")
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
    if not (math.isfinite(args.depth_scale) and args.depth_scale > 0):
        raise UsageError(f"--depth-scale {args.depth_scale}: must be a positive number of metres per PNG unit")
    if args.image:
        writable_file(args.image, "--image")
    if args.target is not None and args.target < 1:
        raise UsageError(f"--target {args.target}: instance ids start at 1 (0 is the background)")


def run(args: argparse.Namespace) -> int:
    from unograsp.plan import (MIN_TARGET_PIXELS, check_depth, depth_coverage, depth_warning, draw_plan,
                               load_inputs, load_names, make_plan, resolve_target, temper_for_depth)

    check_options(args)
    rgb, depth, masks = load_inputs(args.rgb, args.depth, args.masks, args.depth_scale)
    from unograsp.plan import load_camera

    camera = load_camera(args.camera, masks.shape)
    ids = [int(i) for i in np.unique(masks) if i > 0]
    if not ids:
        raise UsageError(f"--masks {args.masks}: no objects (all background)")
    names = load_names(args.names, ids)
    target = resolve_target(args.query, args.target, names, ids)
    seen = int(np.count_nonzero(masks == target))
    if seen < MIN_TARGET_PIXELS:
        raise UsageError(f"target {target}: {seen} visible pixel(s) in --masks is too few to judge what lies on it "
                         f"(at least {MIN_TARGET_PIXELS})")
    check_depth(depth, masks, target)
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
        draw_plan(rgb, masks, plan, args.image)
        plan["image"] = args.image
    sys.stdout.write(json.dumps(plan, indent=1) + "\n")
    if "confidence" in plan:
        note = (f"it would rather ask a person (below {plan['ask_below']:.2f})" if plan["would_rather_ask"]
                else "it would act")
        sys.stderr.write(f"unograsp plan: confidence {plan['confidence']:.2f}: {note}\n")
    return 0
