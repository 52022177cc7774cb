"""Generate synthetic cluttered-bin scenes with MuJoCo (``unograsp generate``).

Objects are dropped into a bin in waves and settled; every view gets RGB,
metric depth, the instance-id map, and per object an amodal mask and its own
depth. Scenes go to DIR/scene_{index:06d}/ in the native format, with
run_config.json and run_summary.json beside them. Scene k depends only on
(--seed, k): any worker count, backend or --resume gives the same bytes.

The folder layout is docs/SCENE_FORMAT.md. A failed scene is retried with
the next sub-seed; one that fails every attempt is counted, named in
run_summary.json and makes the exit code 1 (bad input gives 2), while every
other scene is kept. ``unograsp visualize`` shows a few views as PNG.
The run is :func:`unograsp.sources.synthetic.runner.generate`.
"""

from __future__ import annotations

import argparse

from unograsp.commands._backend_flag import add_backend_argument, backend_of
from unograsp.errors import UsageError, writable_folder


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder (scene_{index:06d}/ per scene)")
    p.add_argument("--scenes", type=int, required=True, help="number of scenes")
    p.add_argument("--start", type=int, default=0, help="index of the first scene (to split a run across machines)")
    p.add_argument("--seed", type=int, default=0, help="run seed; scene k depends on (seed, k) only")
    p.add_argument("--workers", type=int, default=1, help="worker processes (local) or CPUs (local Ray)")
    add_backend_argument(p, "where scenes are made")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (default: start Ray locally)")
    p.add_argument("--objects", default="5-25", help="objects per scene, MIN-MAX (default 5-25)")
    p.add_argument("--views", default="top,tilt", help="cameras, from top,tilt (view ids 0 and 1)")
    p.add_argument("--size", default="640x480", help="image size WIDTHxHEIGHT")
    p.add_argument("--assets", default=None,
                   help="object sources from primitives,household,pybullet (default: every installed one)")
    p.add_argument("--no-shadows", action="store_true", help="render RGB without shadows (faster)")
    p.add_argument("--robot-ready", action="store_true",
                   help="scenes for `unograsp robot`: top camera about 0.8 m up, graspable objects only "
                        "(<= 80 mm across somewhere, <= 1 kg)")
    p.add_argument("--sensor", default="ideal",
                   help="depth sensor model whose observation each view also stores: ideal, stereo, "
                        "structured_light (labels stay from the ideal masks)")
    p.add_argument("--segmenter", default="ideal",
                   help="instance segmenter model whose map each view also stores: ideal, ragged, realistic")
    p.add_argument("--resume", action="store_true", help="keep complete scene folders and make only the missing ones")
    p.add_argument("--restart", action="store_true",
                   help="delete the scene folders and run files already in --out, then generate")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--inject-fault", action="append", default=[], metavar="INDEX:ATTEMPT:KIND",
                   help="testing aid: make attempt ATTEMPT (or * for all) of scene INDEX fail with KIND "
                        "(escape, mesh, error, crash); repeatable")


def _validate(args: argparse.Namespace) -> tuple:
    from unograsp.sim.assets import parse_sources
    from unograsp.sources.synthetic.plan import GenConfig
    from unograsp.sources.synthetic.runner import check_ray_address, parse_faults, parse_range, parse_size, parse_views

    if args.scenes < 1:
        raise UsageError(f"--scenes {args.scenes}: must be at least 1")
    if args.start < 0 or args.seed < 0:
        raise UsageError("--start and --seed must be non-negative")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    args.backend = backend_of(args)
    if args.ray_address and args.backend != "ray":
        raise UsageError("--ray-address needs --backend ray")
    objects, (w, h), views = parse_range(args.objects), parse_size(args.size), parse_views(args.views)
    sources = parse_sources(args.assets)
    faults = parse_faults(args.inject_fault)
    if any(k == "crash" for _, _, k in faults) and args.backend == "local" and args.workers < 2:
        raise UsageError("--inject-fault ...:crash needs --workers 2 or more (it would end this very process)")
    from unograsp.sim.perception import Perception

    try:
        Perception(args.sensor, args.segmenter)
    except ValueError as exc:
        raise UsageError(f"--sensor/--segmenter: {exc}") from None
    cfg = GenConfig(seed=args.seed, objects=objects, views=views, width=w, height=h, sources=tuple(sources),
                    shadows=not args.no_shadows, faults=faults, robot_ready=args.robot_ready,
                    sensor=args.sensor, segmenter=args.segmenter)
    out = writable_folder(args.out, "--out", create=False)
    from unograsp.sim.cache import check_cache_writable

    check_cache_writable()  # workers write prepared meshes and textures there
    if args.backend == "ray" and args.ray_address:
        check_ray_address(args.ray_address)
    return cfg, out


def run(args: argparse.Namespace) -> int:
    from unograsp.sources.synthetic.runner import generate

    cfg, out = _validate(args)
    if args.resume and args.restart:
        raise UsageError("--resume and --restart: choose one")
    return generate(cfg, out, args.start, args.scenes, workers=args.workers, backend=args.backend,
                    ray_address=args.ray_address, resume=args.resume, restart=args.restart, quiet=args.quiet,
                    assets_given=args.assets is not None,
                    options={k: v for k, v in vars(args).items() if not k.startswith("_")})
