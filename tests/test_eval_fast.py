"""The evaluator's shortcuts give exactly what the general code gives.

Each shortcut (numpy's mean in Python, the canonical SoM and NLP text
readers, numpy-free pixel reads, the plain table) is compared with the code
it stands in for, on generated inputs and on perturbed copies of them that
must fall back to the general path.
"""

from __future__ import annotations

import io
import random
import types

import numpy as np
import pytest

from unograsp.evaluation import cli as eval_cli
from unograsp.evaluation.metrics import mean
from unograsp.evaluation.pixels import PixelMaps
from unograsp.traces import STYLES, parse_nlp, parse_som, write_nlp, write_som
from unograsp.traces import parse as parse_mod
from unograsp.unobench.masks import MaskLoader

# ---------------------------------------------------------------- np.mean in Python


# Lengths around each block boundary of numpy's pairwise sum (8, 128 and its halving).
MEAN_LENGTHS = [1, 2, 7, 8, 9, 15, 16, 17, 127, 128, 129, 255, 256, 257, 1000, 4097, 20000]


@pytest.mark.parametrize("n", MEAN_LENGTHS)
def test_mean_is_numpys_to_the_bit(n):
    rng = random.Random(n)
    for kind in range(3):
        if kind == 0:  # metric-like values: few distinct ratios, where order of summation shows
            values = [rng.choice([0.0, 1.0, 1 / 3, 2 / 3, 0.5, 0.99999999, 1e-8]) for _ in range(n)]
        elif kind == 1:  # spread magnitudes
            values = [rng.random() * 10 ** rng.randint(-9, 4) for _ in range(n)]
        else:  # signs mixed
            values = [rng.uniform(-1, 1) for _ in range(n)]
        assert mean(values) == float(np.mean(values))


@pytest.mark.parametrize("n", [1, 8, 200])
def test_mean_of_negative_zeros_is_numpys(n):
    # the sign of a zero sum depends on where numpy's summation starts
    assert str(mean([-0.0] * n)) == str(float(np.mean([-0.0] * n)))


# ---------------------------------------------------------------- canonical text readers


def _random_paths(rng: random.Random, target: int, broken: bool) -> list[list[int]]:
    if rng.random() < 0.25:
        return [[target]]
    paths = []
    for _ in range(rng.randint(1, 3)):
        above = [rng.randint(0, 12) for _ in range(rng.randint(1, 4))]
        if not broken:
            above = list(dict.fromkeys(a for a in above if a != target)) or [target + 1]
        paths.append(above + [target])
    return paths


# What a perturbation does to a canonical text; most of them leave the canonical form.
PERTURBATIONS = [
    lambda s, r: s,  # none
    lambda s, r: s.replace("Object", "object", 1),  # case of the first word (strict reads it, official not)
    lambda s, r: s.replace(" is occluded by", " is  occluded by", 1),  # a double space
    lambda s, r: s.replace("Path2:", "path2:"),  # lower-case separator
    lambda s, r: s.replace(" is occluded by", " is slightly occluded by", 1),  # a degree word
    lambda s, r: s.replace("</answer>", "\n</answer>"),  # newline in the answer block
    lambda s, r: s.replace("<think>", "<THINK>"),  # tag case
    lambda s, r: s.replace("[", "[0", 1),  # a leading zero
    lambda s, r: s + " <answer>[9]</answer>",  # a second answer
    lambda s, r: s.replace("</think>", ""),  # unclosed think
    lambda s, r: (lambda k: s[:k] + s[k + 1:])(r.randrange(len(s))),  # one character dropped
    lambda s, r: (lambda k: s[:k] + r.choice(" \n.:(,)<>0Pp") + s[k:])(r.randrange(len(s))),  # one inserted
]


def _som_texts(seed: int, count: int):
    rng = random.Random(seed)
    for _ in range(count):
        target = rng.randint(1, 12)
        paths = _random_paths(rng, target, broken=rng.random() < 0.3)
        edges = {(p[k + 1], p[k]): (rng.random(), (rng.randint(-5, 700), rng.randint(0, 500)))
                 for p in paths for k in range(len(p) - 1)}
        answer = [rng.randint(0, 15) for _ in range(rng.randint(0, 3))] if rng.random() < 0.3 else None
        text = write_som(paths, edges, rng.choice(STYLES), answer=answer)
        yield target, rng.choice(PERTURBATIONS)(text, rng)


@pytest.mark.parametrize("seed", range(4))
def test_canonical_som_reader_equals_the_general_parser(monkeypatch, seed):
    hits = 0
    for target, text in _som_texts(seed, 400):
        hits += parse_mod._som_canonical(text) is not None
        fast = {p: parse_som(text, target, p) for p in ("official", "strict")}
        with monkeypatch.context() as m:
            m.setattr(parse_mod, "_som_canonical", lambda s: None)  # the general parser only
            general = {p: parse_som(text, target, p) for p in ("official", "strict")}
        assert fast == general, text
        for p in ("official", "strict"):
            short = parse_mod.som_canonical(text, p)
            if short is not None:
                assert short == (general[p].answer, general[p].paths, general[p].error)
    assert 50 < hits < 400  # both paths were taken


NAME_WORDS = ["red", "mug", "at", "is", "occluded", "by", "Object", "path", "Path1", "box-2", "o'clock", "x_y",
              "not", "with", "the", "A" * 16]


def _nlp_texts(seed: int, count: int):
    rng = random.Random(seed)
    for _ in range(count):
        target = rng.randint(1, 8)
        paths = _random_paths(rng, target, broken=rng.random() < 0.3)
        ids = {i for p in paths for i in p}
        names = {i: (" ".join(rng.choice(NAME_WORDS) for _ in range(rng.randint(1, 7))),
                     (rng.randint(0, 30), rng.randint(0, 25))) for i in ids | set(range(16))}
        edges = {(p[k + 1], p[k]): (rng.random() if rng.random() < 0.8 else None, None)
                 for p in paths for k in range(len(p) - 1)}
        answer = [rng.randint(0, 15) for _ in range(rng.randint(0, 3))] if rng.random() < 0.3 else None
        text = write_nlp(paths, edges, names, answer=answer)
        yield target, rng.choice(PERTURBATIONS)(text, rng)


class _ArrayAsPixels:
    """A pixel map over a numpy array, as the evaluator's reader gives one."""

    is_pixel_map = True

    def __init__(self, arr):
        self.shape, self._arr, self.text_memo = arr.shape, arr, {}

    def item(self, y, x):
        return int(self._arr[y, x])


@pytest.mark.parametrize("seed", range(4))
def test_canonical_nlp_reader_equals_the_general_parser(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    imap = rng.integers(0, 9, size=(24, 28)).astype(np.int32)  # points also fall outside it
    pixels = _ArrayAsPixels(imap)
    hits = 0
    for target, text in _nlp_texts(seed, 300):
        hits += parse_mod._nlp_canonical(text) is not None
        for offset in ((0, 0), (2, 1)):
            fast = {p: parse_nlp(text, target, pixels, offset=offset, protocol=p) for p in ("official", "strict")}
            with monkeypatch.context() as m:
                m.setattr(parse_mod, "_nlp_canonical", lambda s: None)
                general = {p: parse_nlp(text, target, imap, offset=offset, protocol=p)
                           for p in ("official", "strict")}
            assert fast == general, text
    assert 50 < hits < 300


# ---------------------------------------------------------------- pixel reads


def _save(path, arr):
    np.save(path, arr)
    return path


# Map files and how they are written; each must read as MaskLoader reads it.
MAP_CASES = [
    ("uint8", lambda a: a.astype(np.uint8)),
    ("int32", lambda a: a.astype(np.int32)),
    ("int16 negative ids", lambda a: (a - 3).astype(np.int16)),
    ("uint16 big-endian", lambda a: a.astype(">u2")),
    ("int64", lambda a: a.astype(np.int64)),
    ("Fortran order", lambda a: np.asfortranarray(a.astype(np.int32))),
    ("bool", lambda a: a > 4),  # MaskLoader's conversion
    ("3-D", lambda a: a[:, :, None].astype(np.int32)),  # not a map
    ("float", lambda a: a.astype(np.float32)),  # not a map
]


@pytest.mark.parametrize("name, make", MAP_CASES, ids=[c[0] for c in MAP_CASES])
def test_pixel_maps_read_what_mask_loader_reads(tmp_path, name, make):
    arr = make(np.random.default_rng(1).integers(0, 9, size=(5, 7)))
    _save(tmp_path / "image_000003.npy", arr)
    maps, masks = PixelMaps(tmp_path), MaskLoader(tmp_path)
    pixels, loader = maps(3), masks(3)
    assert (pixels is None) == (loader is None)
    assert maps.missing == masks.missing
    if loader is not None:
        assert pixels.shape == loader.shape
        for y in range(5):
            for x in range(7):
                got = pixels.item(y, x) if getattr(pixels, "is_pixel_map", False) else int(pixels[y, x])
                assert got == int(loader[y, x])


def test_pixel_maps_report_missing_and_broken_files_as_mask_loader(tmp_path):
    _save(tmp_path / "image_000001.npy", np.ones((4, 4), dtype=np.int32))
    (tmp_path / "image_000002.npy").write_bytes((tmp_path / "image_000001.npy").read_bytes()[:-8])  # short
    (tmp_path / "image_000004.npy").write_bytes(b"not a map")
    pixels, loader = PixelMaps(tmp_path), MaskLoader(tmp_path)
    for image_id in (1, 2, 3, 4):  # 3 has no file
        assert (pixels(image_id) is None) == (loader(image_id) is None)
    assert pixels.missing == loader.missing
    assert set(pixels.missing) == {2, 3, 4}


# ---------------------------------------------------------------- the printed table


def _rich_text(blocks) -> str:
    from rich.console import Console
    from rich.table import Table

    buf = io.StringIO()
    console = Console(file=buf, highlight=False, width=80)
    for block in blocks:
        if block[0] == "table":
            table = Table(title=block[1], title_justify="left")
            for k, name in enumerate(block[2]):
                table.add_column(name, justify="left" if k == 0 else "right")
            for row in block[3]:
                table.add_row(*row)
            console.print(table)
        elif block[0] == "line":
            console.print(block[1], soft_wrap=True, markup=False)
        else:
            console.print()
    return buf.getvalue()


def _result(values, n=3):
    groups = {g: {"n": n, **{m: values for m in eval_cli.METRICS}} for g in eval_cli.GROUPS}
    return {"setting": "nlp", "protocol": "official", "groups": groups, "balanced_sr_f1": values,
            "coverage": {"gt": 4, "predicted": 3, "scored": 3}, "parse_failures": 1, "path_metrics": values is not None,
            "points": {"parsed": 7, "hits": 5, "misses": 2}, "duplicates": 2, "missing_masks": ["a/b.npy (missing)"]}


# (results, pred path, examples, whether the plain writer takes it)
PRINT_CASES = [
    ([_result(0.8123)], "preds/test_nlp_pred.jsonl", [], True),  # the usual table
    ([_result(1.0, n=12345), _result(0.0)], "p.jsonl", ["line 3: not valid JSON"], True),  # two, exactly 80 wide
    ([_result(1.0, n=123456)], "p.jsonl", [], False),  # 81 columns: rich shrinks it
    ([_result(None)], "p.jsonl", [], True),  # challenge: dashes
    ([_result(0.5)], "a/" + "x" * 90 + ".jsonl", [], False),  # title longer than the table: rich wraps it
    ([_result(0.5)], "préds.jsonl", [], False),  # not ASCII
    ([_result(0.5)], "a:smile:b.jsonl", [], False),  # an emoji code
]


@pytest.mark.parametrize("results, pred, examples, plain", PRINT_CASES)
def test_plain_table_is_what_rich_prints(monkeypatch, results, pred, examples, plain):
    for var in ("FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "COLUMNS", "LINES", "TERM_PROGRAM"):
        monkeypatch.delenv(var, raising=False)
    blocks = eval_cli._blocks(results, examples, types.SimpleNamespace(pred=pred))
    text = eval_cli._plain(blocks, io.StringIO())
    assert (text is not None) == plain
    if plain:
        assert text == _rich_text(blocks)


def test_plain_table_leaves_terminals_to_rich():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    blocks = eval_cli._blocks([_result(0.5)], [], types.SimpleNamespace(pred="p.jsonl"))
    assert eval_cli._plain(blocks, Tty()) is None


# ---------------------------------------------------------------- one reading for two protocols


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_a_shared_parse_cache_changes_no_result(setting):
    from unograsp.evaluation.evaluate import evaluate

    texts = list(_som_texts(7, 300) if setting == "som" else _nlp_texts(7, 300))
    gt = [{"image_id": k // 16 + 1, "query_object": k % 16, "occlusion_paths": [[(k + 3) % 16, k % 16]],
           "top_objects": [(k + 3) % 16], "new_difficulty": ("Easy", "Hard")[k % 2]} for k in range(len(texts))]
    preds = [{"image_id": g["image_id"], "query_object": g["query_object"], "model_output": text}
             for g, (_, text) in zip(gt, texts)]
    imap = np.random.default_rng(3).integers(0, 9, size=(24, 28)).astype(np.int32)
    maps = {}
    loader = lambda image_id: maps.setdefault(image_id, _ArrayAsPixels(imap))  # noqa: E731
    cache: dict = {}
    for protocol in ("official", "strict", "official"):  # the third call reads everything from the cache
        kw = {"instance_map_loader": loader} if setting == "nlp" else {}
        alone = evaluate(gt, preds, setting, protocol, **kw)
        shared = evaluate(gt, preds, setting, protocol, parse_cache=cache, **kw)
        assert shared == alone
    assert len(cache) == len(set(texts[k][1] for k in range(len(texts))))
