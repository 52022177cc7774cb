"""Evaluate predictions against ground truth (spec §5), official and/or strict protocol.

Prints one table per protocol (per difficulty: n, SR-P, SR-R, SR-F1, OP, OR,
F1_rel, MP_NED as percentages; Balanced SR-F1; coverage; parse failures) and
what could not be used (broken lines, unknown ids, duplicates, missing masks).
A SoM answer on a bench whose reasoners read a segmenter's map
(``meta_data/perception.json`` beside the GT file names segments that are not
their own object: merges, split parts) is mapped back to object ids first,
as the robot does (:func:`unograsp.sim.segmenter.object_ids`).
``--json OUT`` writes the schema of docs/INTERFACES.md with fractions in [0, 1]; with
``--protocol both`` the official object is written with the strict one under
its extra key ``"strict"``. ``--per-query OUT.jsonl`` writes one record per
scored query (docs/INTERFACES.md).

Nothing heavy is imported before the options are parsed, so ``--help`` is fast
(the names of groups and metrics come from modules that import nothing). The
tables are :mod:`unograsp.evaluation.format`'s, the refusals
:mod:`unograsp.evaluation.checks`'.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from unograsp.errors import UsageError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of ``unograsp eval``."""
    parser.add_argument("--pred", required=True, metavar="PRED.jsonl",
                        help="predictions JSONL ({index, image, image_id, query_object, human, model_output} a line), "
                             "or with --challenge a submission (JSONL or JSON list of {test_index, output})")
    parser.add_argument("--gt", required=True, metavar="GT.json", help="ground truth: the {split}_GT.json array of GT rows; where the bench beside it "
                             "has meta_data/perception.json, SoM answers in segment ids (merges, split parts) are "
                             "mapped back to object ids first")
    parser.add_argument("--setting", choices=("som", "nlp"), default=None,
                        help="som (object ids) or nlp (names and points read through the instance maps); "
                             "default: nlp when the prediction file name contains '_nlp', else som")
    parser.add_argument("--masks", metavar="DIR", default=None,
                        help="folder of instance maps image_{id:06d}.npy for nlp; "
                             "default: the 'annotations' folder beside the GT file")
    parser.add_argument("--protocol", choices=("official", "strict", "both"), default="official",
                        help="official: the released evaluators' numbers (epsilon P/R/F1, GT queries without a "
                             "prediction skipped, last duplicate wins); strict: no epsilon, missing or unparseable "
                             "predictions score 0, first duplicate wins; both: report the two (default: official)")
    parser.add_argument("--real-crop", action="store_true",
                        help="predicted points are in the 1200x1200 centre crop of a 1944x1200 real image: "
                             "add (372, 0) before reading the instance map (the released real split, whose maps are "
                             "uncropped; not for benches built by unograsp, whose real maps are cropped already)")
    parser.add_argument("--dataset-type", "--dataset_type", choices=("synthetic", "real"), default=None,
                        help="the released evaluator's name for the same choice: 'real' is --real-crop")
    parser.add_argument("--challenge", action="store_true",
                        help="--pred is a challenge submission: test_index indexes the GT rows in order and output "
                             "is the answer only ([3, 5] for som, [[x, y], ...] for nlp); path metrics are not available")
    parser.add_argument("--json", metavar="OUT", default=None,
                        help="also write the results as JSON to OUT: {protocol, setting, groups: {No-Occ|Easy|Medium|"
                             "Hard: {n, SR-P, SR-R, SR-F1, OP, OR, F1_rel, MP_NED}}, balanced_sr_f1, coverage: {gt, "
                             "predicted, scored}, parse_failures} with fractions in [0, 1], plus the counts of unusable "
                             "input; with --protocol both the strict results sit under the key 'strict'")
    parser.add_argument("--quiet", action="store_true",
                        help="print nothing but errors (the results still go to --json and --per-query)")
    parser.add_argument("--per-query", metavar="OUT.jsonl", default=None,
                        help="also write one JSON object a line per scored query: image_id, query_object, group, "
                             "answer, paths, SR-P, SR-R, SR-F1, OP, OR, F1_rel, MP_NED (fractions: a group's mean is "
                             "its table figure), error, gt_top_objects, gt_paths, pred_index (0-based line of the "
                             "prediction used) and protocol")


def _setting(args: argparse.Namespace) -> str:
    if args.setting:
        return args.setting
    return "nlp" if "_nlp" in Path(args.pred).name.lower() else "som"


def _masks_root(args: argparse.Namespace) -> Path:
    return Path(args.masks) if args.masks else Path(args.gt).resolve().parent / "annotations"


def _masks(args: argparse.Namespace):
    from unograsp.unobench.masks import MaskLoader

    root = _masks_root(args)
    if not root.is_dir():
        how = "--masks" if args.masks else "default --masks (the 'annotations' folder beside the GT file)"
        raise UsageError(f"instance-map folder not found: {root} ({how}); the nlp setting needs it")
    # Queries are visited image by image: each map is opened once; only the looked-up pixels are read.
    return MaskLoader(root, max_cached=4, by_pixel=True)


def _out_path(value: str | None, flag: str) -> Path | None:
    if value is None:
        return None
    out = Path(value)
    if out.is_dir():
        raise UsageError(f"cannot write {flag} {out}: it is a folder, expected a file name")
    if not out.parent.is_dir():
        raise UsageError(f"cannot write {flag} {out}: folder {out.parent} does not exist")
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``unograsp eval``; returns the exit code."""
    import gc

    # The command builds tens of thousands of records and frees little: the cyclic
    # collector would only rescan them while they pile up (evaluate() pauses it too).
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _run(args)
    finally:
        if was_enabled:
            gc.enable()


def _segments(args: argparse.Namespace):
    """``image_id -> {segment: object ids}`` of the bench beside the GT file, or None where it names none."""
    from unograsp.unobench import layout

    root = Path(args.gt).resolve().parent
    if not (root / layout.META / layout.PERCEPTION_FILE).is_file():
        return None
    from unograsp.unobench.reader import UnoBench, UnoBenchError

    try:
        bench = UnoBench(root)
        known = {int(k): bench.segments(int(k)) for k in bench.perception.get("images", {}) if str(k).isdigit()}
    except (UnoBenchError, ValueError, OSError, AttributeError) as exc:  # a damaged perception.json
        raise UsageError(f"{root / layout.META / layout.PERCEPTION_FILE}: unreadable segments ({exc})") from None
    known = {k: v for k, v in known.items() if v}
    return known.get if known else None


def _run(args: argparse.Namespace) -> int:
    from unograsp.evaluation.checks import check_setting, nothing_scored
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.evaluation.format import print_results
    from unograsp.evaluation.readers import load_gt, load_predictions, load_submission
    from unograsp.runs import check_disjoint

    setting = _setting(args)
    real_crop = args.real_crop or args.dataset_type == "real"
    out = _out_path(args.json, "--json")
    per_query = _out_path(args.per_query, "--per-query")
    check_disjoint([("--json", out), ("--per-query", per_query)],
                   [("--pred", args.pred), ("--gt", args.gt), ("--masks", _masks_root(args) if setting == "nlp" else None)])
    gt_rows = load_gt(args.gt)
    loaded = load_submission(args.pred) if args.challenge else load_predictions(args.pred)
    check_setting(loaded.records, setting, args.pred)
    loader = _masks(args) if setting == "nlp" else None
    segments = _segments(args) if setting == "som" else None
    names = ("official", "strict") if args.protocol == "both" else (args.protocol,)
    # Records with confidences (unograsp.reasoners.confidence) get their calibration scored too.
    scored = not args.challenge and any(isinstance(r, dict) and ("confidence" in r or "edge_probs" in r)
                                        for r in loaded.records)
    results = [
        evaluate(gt_rows, loaded.records, setting, name, instance_map_loader=loader, real_crop=real_crop,
                 challenge=args.challenge, malformed_lines=loaded.malformed,
                 per_query=per_query is not None or (scored and k == 0), segments=segments)
        for k, name in enumerate(names)
    ]
    why = nothing_scored(results, loaded.records, args.pred, args.gt, args.challenge)
    if why:
        raise UsageError(why)
    records = [res.pop("queries") for res in results]
    if not args.quiet:
        print_results(results, loaded.examples, args.pred)
    if scored:
        from unograsp.evaluation.confidence import confidence_report, format_report

        calib = confidence_report(gt_rows, loaded.records, records[0])
        if calib:
            if not args.quiet:
                print(format_report(calib))
            results[0]["confidence"] = calib
    if out is not None:
        payload = dict(results[0])
        if len(results) == 2:
            payload["strict"] = results[1]
        _write(out, "--json", json.dumps(payload, indent=2) + "\n")
    if per_query is not None:
        _write(per_query, "--per-query", "".join(json.dumps(r) + "\n" for recs in records for r in recs))
    return 0


def _write(path: Path, flag: str, text: str) -> None:
    from unograsp.runs import write_text_atomic

    try:  # whole or not at all: a script reading OUT never sees a part of it
        write_text_atomic(path, text)
    except OSError as exc:
        raise UsageError(f"cannot write {flag} {path}: {exc.strerror or exc}") from None
