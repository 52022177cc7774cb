"""A seeded generator of messy evaluation cases: GT, instance maps and odd model outputs.

Used by the differential tests (our evaluator against hand-derived
expectations and, where available, against the released scripts) and by
``benchmarks/bench_eval_vs_released.py``. Outputs mix well-formed traces with
broken and missing tags, case variants, repeated and non-linking relations,
points on the background and outside the image, unicode and very long lines.

``safe=True`` leaves out what makes the released scripts stop with an
exception instead of a score (coordinates that are no number such as
``1.2.3``, or so long that they overflow; NLP prediction lines that are not
JSON or lack ``model_output``), so that both tools can read the same files.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from unograsp.difficulty import LEVELS as GROUPS

NAMES = ["red box", "blue can", "café mug", "红色盒子", "toy gun", "Object 7 lid", "cat food", "path: tin",
         "bowl at home", "AT sign", "x", "green\tbottle"]
JUNK = ["", " ", "\n", "\t", "So:", "…", "→", "ü", "🙂", "Path", "(3, 4)", "[1]", "</think>", "<think>", "<answer>",
        "Object", "object 3", "at (", "is occluded by", "Path9:", "\u00a0", "\u2003", "x" * 3000]


@dataclass
class Case:
    """One generated case: GT rows, prediction records and instance maps by image id."""

    gt: list[dict] = field(default_factory=list)
    som: list[dict] = field(default_factory=list)
    nlp: list[dict] = field(default_factory=list)
    maps: dict[int, np.ndarray] = field(default_factory=dict)
    missing_maps: set[int] = field(default_factory=set)

    def write(self, root: Path) -> None:
        """Write ``GT.json``, ``som.jsonl``, ``nlp.jsonl`` and ``annotations/image_{id:06d}.npy`` under root."""
        (root / "annotations").mkdir(parents=True, exist_ok=True)
        for iid, imap in self.maps.items():
            if iid not in self.missing_maps:
                np.save(root / "annotations" / f"image_{iid:06d}.npy", imap)
        (root / "GT.json").write_text(json.dumps(self.gt, ensure_ascii=False))
        for name, recs in (("som", self.som), ("nlp", self.nlp)):
            with open(root / f"{name}.jsonl", "w", encoding="utf-8") as fh:
                for k, r in enumerate(recs):
                    # Every other line escapes non-ASCII, the rest keep it raw: both are valid JSON.
                    fh.write(r if isinstance(r, str) else json.dumps(r, ensure_ascii=k % 2 == 0) + "\n")


class _Scene:
    """An instance map of vertical bands, one per object, with background gaps."""

    def __init__(self, rng: random.Random, n_obj: int, w: int, h: int, dtype: str = "int32") -> None:
        self.w, self.h = w, h
        self.map = np.zeros((h, w), dtype=dtype)
        band = w // (n_obj + 1)
        self.centre = {}
        for k in range(1, n_obj + 1):
            x0 = k * band - band // 2 + 1
            self.map[2:h - 2, x0:x0 + max(band - 3, 1)] = k
            self.centre[k] = (x0 + max(band - 3, 1) // 2, h // 2)
        self.rng = rng

    def point(self, obj: int, safe: bool) -> tuple[str, str]:
        """Coordinates (as text) that hit ``obj`` mostly, else background, out of range or odd numbers."""
        r = self.rng.random()
        cx, cy = self.centre.get(obj, (0, 0))
        if r < 0.7:
            x, y = cx, cy
            if self.rng.random() < 0.3:
                return f"{x}.5", f"{y}.{self.rng.choice(['0', '5', '49', '51'])}"  # rounding half to even
            return str(x), str(y)
        if r < 0.8:
            return "0", str(self.rng.randrange(self.h))  # background column
        if r < 0.88:
            return str(self.w + self.rng.randrange(5)), str(cy)  # outside the image
        if r < 0.94 or safe:
            return str(self.rng.randrange(self.w * 2)), str(self.rng.randrange(self.h * 2))
        return self.rng.choice([("1.2.3", "4"), (".", "5"), ("9" * 400, "1"), ("007", "٣")])


def _gt_paths(rng: random.Random, target: int, n_obj: int) -> list[list[int]]:
    if rng.random() < 0.3:
        return [[target]]
    others = [i for i in range(1, n_obj + 1) if i != target]
    paths = []
    for _ in range(rng.randint(1, 3)):
        paths.append(rng.sample(others, rng.randint(1, min(3, len(others)))) + [target])
    return [list(p) for p in dict.fromkeys(tuple(p) for p in paths)]


def _difficulty(paths: list[list[int]], rng: random.Random) -> str:
    k = min(len(p) for p in paths) - 1
    if rng.random() < 0.1:
        return rng.choice(GROUPS)  # a label that disagrees with the paths
    return GROUPS[min(k, 3)]


def _sp(rng: random.Random) -> str:
    return rng.choice([" ", " ", " ", "  ", "\n", "\t", " \n "])


def _case(rng: random.Random, word: str) -> str:
    r = rng.random()
    return word.upper() if r < 0.05 else word.capitalize() if r < 0.1 else word


def _tag(rng: random.Random, name: str, closing: bool = False) -> str:
    t = f"</{name}>" if closing else f"<{name}>"
    r = rng.random()
    if r < 0.02:  # letters that case-fold to ASCII: long s and the Kelvin sign
        return t.replace("s", "\u017f").replace("k", "\u212a")
    return _case(rng, t) if r < 0.15 else t


def _som_step(rng: random.Random, child: int, parent: int) -> str:
    r = rng.random()
    if r < 0.75:
        return f"Object {child} is occluded by object {parent}."
    if r < 0.85:
        return f"Object{_sp(rng)}{child}{_sp(rng)}is occluded by object{_sp(rng)}{parent}."
    if r < 0.9:
        return f"object {child} is occluded by Object {parent}."
    return f"Object {child} is {rng.choice(['slightly', 'mostly'])} occluded by object {parent}."


def _nlp_step(rng: random.Random, scene: _Scene, names: dict, child: int, parent: int, safe: bool) -> str:
    (x1, y1), (x2, y2) = scene.point(child, safe), scene.point(parent, safe)
    at = "AT" if rng.random() < 0.05 else "at"
    verb = rng.choice(["is occluded by"] * 8 + ["IS OCCLUDED BY", "is mostly occluded by"])
    return (f"{names[child]}{_sp(rng)}{at} ({x1},{rng.choice(['', ' ', '  '])}{y1}) {verb} "
            f"{names[parent]} at ({x2}, {y2}) with the occlusion ratio of {rng.randrange(100)}%.")


def _think(rng: random.Random, paths: list[list[int]], step, top_sentence, n_obj: int) -> str:
    """A think text for predicted paths, with repeated, non-linking and junk steps mixed in."""
    parts = []
    for k, path in enumerate(paths, 1):
        steps = [step(path[i + 1], path[i]) for i in reversed(range(len(path) - 1))]
        if rng.random() < 0.1 and steps:
            steps.append(steps[-1])  # a repeated relation
        if rng.random() < 0.1:
            a, b = rng.sample(range(1, n_obj + 2), 2)
            steps.insert(rng.randrange(len(steps) + 1), step(a, b))  # a relation that does not link up
        steps.append(top_sentence(path[0]))
        head = rng.choice(["Path{k}:", "Path{k}:", "path{k}:", "Path:", "Path {k}:", ""]).format(k=k)
        parts.append(head + " " + _sp(rng).join(steps))
    if rng.random() < 0.2:
        parts.insert(rng.randrange(len(parts) + 1), rng.choice(JUNK))
    return _sp(rng).join(parts)


def _wrap(rng: random.Random, think: str, answer: str) -> str:
    r = rng.random()
    t_open, t_close = _tag(rng, "think"), _tag(rng, "think", True)
    a_open, a_close = _tag(rng, "answer"), _tag(rng, "answer", True)
    if r < 0.6:
        return f"{t_open}{think}{t_close}\n{a_open}{answer}{a_close}"
    if r < 0.68:
        return f"{a_open}{answer}{a_close}"  # no think
    if r < 0.74:
        return f"{t_open}{think}{t_close}"  # no answer
    if r < 0.78:
        return f"{t_open}{think}\n{a_open}{answer}{a_close}"  # think never closed
    if r < 0.82:
        return f"{t_open}{rng.choice(['', '  ', chr(10)])}{t_close}{a_open}{answer}{a_close}"  # empty think
    if r < 0.86:
        return f"{t_open}{think}{t_close}{a_open}{answer}"  # answer never closed
    if r < 0.9:
        return f"preamble {rng.choice(JUNK)}\n{t_open}{think}{t_close} and {a_open}{answer}{a_close}{a_open}[1]{a_close}"
    if r < 0.94:
        return rng.choice(JUNK) + think + answer  # no tags at all
    return f"{t_open}{think}{t_close}{t_open}Object 1 is not occluded.{t_close}\n{a_open}{answer}{a_close}"


def _som_answer(rng: random.Random, tops: list[int]) -> str:
    r = rng.random()
    body = ", ".join(map(str, tops))
    if r < 0.7:
        return f"[{body}]"
    return rng.choice([f" [{body}] ", f"[{body},\n1]", f"['{tops[0]}', 2.0]", "[True]", "[[1]]", "[one]", "[]",
                       f"{tops[0]}", f"[0{tops[0]}]", f"[{body}] and [9]", f"[{body}", "[1e400]", "[-1, 2]"])


def _nlp_answer(rng: random.Random, scene: _Scene, names: dict, tops: list[int], safe: bool) -> str:
    items = []
    for t in tops:
        x, y = scene.point(t, safe)
        r = rng.random()
        if r < 0.75:
            items.append(f"<points {x} {y}>{names.get(t, 'thing')}</points>")
        else:
            items.append(rng.choice([f"<POINTS {x} {y}>{names.get(t, 'thing')}</Points>",
                                     f"<points {x}, {y}>thing</points>", f"<points {x}\n{y}>thing</points>",
                                     f"<points {x} {y}>two\nlines</points>", f"<points {x} {y}>unclosed",
                                     f"<points {x} {y}></points>"]))
    return "[" + ", ".join(items) + "]"


def _pred_paths(rng: random.Random, paths: list[list[int]], target: int, n_obj: int) -> list[list[int]]:
    r = rng.random()
    if r < 0.5:
        return [list(p) for p in paths]
    if r < 0.7:
        return [list(p) for p in paths[:1]]
    if r < 0.85:
        return [[rng.randint(1, n_obj + 1), target]] + [list(p) for p in paths[1:]]
    return [[target]]


def make_case(seed: int, n_images: int, n_obj: int = 8, size: tuple[int, int] = (64, 48),
              safe: bool = True, messy: float = 1.0, dtype: str = "int32") -> Case:
    """A seeded messy case; ``messy=0`` gives only well-formed outputs of the (perturbed) paths.

    Args:
        seed: the random seed.
        n_images: images, each with ``n_obj`` objects; every object is queried once.
        size: instance map ``(width, height)``.
        safe: leave out what stops the released scripts with an exception.
        messy: probability that an output is mangled.
        dtype: of the instance maps (``"uint8"`` keeps 4,000 maps of 640x480 at 1.2 GB).
    """
    rng = random.Random(seed)
    case = Case()
    w, h = size
    for iid in range(1, n_images + 1):
        scene = _Scene(rng, n_obj, w, h, dtype)
        case.maps[iid] = scene.map
        if rng.random() < 0.05:
            case.missing_maps.add(iid)
        names = {k: rng.choice(NAMES) for k in range(1, n_obj + 2)}
        for target in range(1, n_obj + 1):
            paths = _gt_paths(rng, target, n_obj)
            row = {"image_id": iid, "query_object": target, "occlusion_paths": paths,
                   "top_objects": sorted({p[0] for p in paths}), "new_difficulty": _difficulty(paths, rng),
                   "scene_id": f"s{iid}", "view_id": 0}
            r = rng.random()
            if r < 0.05:
                del row["top_objects"]  # the paths' first ids
            elif r < 0.08:
                del row["new_difficulty"]  # "Easy"
            elif r < 0.1 and paths == [[target]]:
                row["occlusion_paths"] = []  # read as [[target]]
            elif r < 0.13:
                del row["image_id"]
                row["image"] = f"images/image_{iid:06d}.png"  # the id from the image path
            case.gt.append(row)
            if rng.random() < 0.08:
                continue  # no prediction for this query
            pred = _pred_paths(rng, paths, target, n_obj)
            tops = sorted({p[0] for p in pred}) if rng.random() < 0.8 else [rng.randint(1, n_obj + 1)]
            mangle = rng.random() < messy
            if mangle:
                som_think = _think(rng, pred, lambda c, p: _som_step(rng, c, p),
                                   lambda t: f"Object {t} is not occluded.", n_obj)
            else:
                som_think = " ".join(" ".join(f"Object {p[i + 1]} is occluded by object {p[i]}." for i in
                                              reversed(range(len(p) - 1))) + f" Object {p[0]} is not occluded."
                                     for p in pred)
            nlp_think = _think(rng, pred, lambda c, p: _nlp_step(rng, scene, names, c, p, safe),
                               lambda t: "{} at ({}, {}) is not occluded.".format(names[t], *scene.point(t, safe)),
                               n_obj)
            som_text = _wrap(rng, som_think, _som_answer(rng, tops)) if mangle else (
                f"<think>{som_think}</think>\n<answer>[{', '.join(map(str, tops))}]</answer>")
            nlp_text = (_wrap(rng, nlp_think, _nlp_answer(rng, scene, names, tops, safe)) if mangle else
                        f"<think>{nlp_think}</think>\n<answer>{_nlp_answer(rng, scene, names, tops, True)}</answer>")
            base = {"index": len(case.gt) - 1, "image_id": iid, "query_object": target, "human": "<image>\nq",
                    "extra": {"latency_s": rng.random()}}
            if rng.random() < 0.05:
                del base["image_id"]
                base["image"] = f"images/image_{iid:06d}.png"
            case.som.append({**base, "model_output": som_text})
            case.nlp.append({**base, "model_output": nlp_text})
            if rng.random() < 0.03:  # a later duplicate: the last one counts
                case.som.append({**base, "model_output": "<answer>[1]</answer>"})
                case.nlp.append({**base, "model_output": "<think>x</think><answer>[]</answer>"})
    # Records that join no GT query.
    for recs in (case.som, case.nlp):
        recs.append({"image_id": n_images + 7, "query_object": 1, "model_output": "<answer>[1]</answer>"})
        recs.append({"image_id": 1, "query_object": n_obj + 5, "model_output": "<answer>[2]</answer>"})
    if not safe:
        case.som.append("not json\n")
        case.nlp.append("{broken\n")
        case.nlp.append({"image_id": 1, "query_object": 1})
    return case
