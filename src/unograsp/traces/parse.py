"""Parsers of model outputs: ``<think>`` paths and ``<answer>`` ids (spec §5).

Two protocols share one code path and differ only by an option set:

* ``"official"`` reproduces the released UnoBench evaluators, quirks included,
  so that our numbers equal theirs. Each quirk is named where it is coded.
* ``"strict"`` is our cleaner reading: case-insensitive, reads the degree
  style, rejects broken chains and reports what failed.

No parser raises on any input: a bad output is ``ok=False`` with ``error`` set.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from unograsp.degrees import DEGREES
from unograsp.traces.relations import RelationFinder

PROTOCOLS = ("official", "strict")


@dataclass
class ParsedOutput:
    """What a parser read from one model output.

    Attributes:
        answer: predicted top ids (misses and duplicates removed, order kept).
        paths: predicted occlusion paths, each top first, target last.
        ok: False when the output could not be read (see ``error``).
        error: why ``ok`` is False, else None.
        has_think: a closed ``<think>...</think>`` block was found.
        has_answer: a closed ``<answer>...</answer>`` block was found.
        answer_points: NLP only, the raw ``(x, y)`` of each answer point (before offset).
        points: NLP only, how many coordinates were looked up in the instance map
            (answer points, both ends of every relation, single mentions), as the
            released tool counts them in its "Total parsed coordinates".
        hits: NLP only, how many of those landed on an object (id > 0).
    """

    answer: list[int] = field(default_factory=list)
    paths: list[list[int]] = field(default_factory=list)
    ok: bool = True
    error: str | None = None
    has_think: bool = False
    has_answer: bool = False
    answer_points: list[tuple[float, float]] = field(default_factory=list)
    points: int = 0
    hits: int = 0


class _Options(NamedTuple):
    """The knobs that make a protocol; one instance per protocol below."""

    name: str
    som_answer: re.Pattern
    path_split: re.Pattern
    som_relation: re.Pattern
    som_object: re.Pattern
    nlp_answer_open: re.Pattern
    nlp_answer_close: re.Pattern
    nlp_points: re.Pattern  # the reference form; _points finds the same matches linearly
    nlp_points_head: re.Pattern  # nlp_points up to its ``>``
    nlp_points_close: re.Pattern
    nlp_relation: re.Pattern  # the reference form; nlp_relations finds the same matches linearly
    nlp_relations: RelationFinder
    nlp_mention: re.Pattern  # a part without relation: its first point (see mention_anywhere)
    mention_anywhere: bool  # official: nlp_mention is searched as is (linear); strict: through nlp_relations
    strip_parts: bool  # official: each Path part is stripped before reading (it moves where a name may start)
    no_think_is_target: bool  # SoM: missing think -> [[target]] (official) or [] (strict); NLP is [] in both
    strict_chain: bool  # broken or cyclic chains are errors; misses dropped from paths


_NUM = r"([\d\.]+)"
_DEGREE = rf"(?:(?:{'|'.join(DEGREES)})\s+)?"

OFFICIAL = _Options(
    name="official",
    # Quirk: no DOTALL, so an answer list spanning lines is not matched -> [].
    som_answer=re.compile(r"<answer>\s*(\[.*?\])\s*</answer>", re.IGNORECASE),
    # Quirk: case-sensitive, so "path1:" is not a separator.
    path_split=re.compile(r"Path\d*:"),
    # Quirk: case-sensitive ("object 3 is occluded by Object 4" is no relation) and
    # exact wording, so the degree style ("is slightly occluded by") is not a relation;
    # any whitespace run may stand between the words around the ids.
    som_relation=re.compile(r"Object\s+(\d+)\s+is occluded by object\s+(\d+)"),
    som_object=re.compile(r"Object\s+(\d+)"),
    # The NLP answer block and its points are case-insensitive; a point does
    # not span lines (no DOTALL), the block may.
    nlp_answer_open=re.compile(r"<answer>", re.IGNORECASE),
    nlp_answer_close=re.compile(r"</answer>", re.IGNORECASE),
    nlp_points=re.compile(rf"<points\s+{_NUM}\s+{_NUM}>(.*?)</points>", re.IGNORECASE),
    nlp_points_head=re.compile(rf"<points\s+{_NUM}\s+{_NUM}>", re.IGNORECASE),
    nlp_points_close=re.compile(r"</points>", re.IGNORECASE),
    nlp_relation=re.compile(
        rf"(.+?)\s+at\s+\({_NUM},\s*{_NUM}\)\s+is occluded by\s+(.+?)\s+at\s+\({_NUM},\s*{_NUM}\)",
        re.IGNORECASE,
    ),
    nlp_relations=RelationFinder(r"\s+is occluded by", re.IGNORECASE),
    # Quirk: a part without relation reads the first case-sensitive "at (x, y)",
    # even inside a word ("cat (3, 4)"), and counts only when it hits an object.
    nlp_mention=re.compile(rf"at\s+\({_NUM},\s*{_NUM}\)"),
    mention_anywhere=True,
    strip_parts=True,
    no_think_is_target=True,
    strict_chain=False,
)

_I = re.IGNORECASE
_IS = re.IGNORECASE | re.DOTALL
STRICT = _Options(
    name="strict",
    som_answer=re.compile(r"<answer>\s*(\[.*?\])\s*</answer>", _IS),
    path_split=re.compile(r"path\s*\d*\s*:", _I),
    som_relation=re.compile(rf"object\s+(\d+)\s+is\s+{_DEGREE}occluded\s+by\s+object\s+(\d+)", _I),
    som_object=re.compile(r"object\s+(\d+)", _I),
    nlp_answer_open=re.compile(r"<answer>", _I),
    nlp_answer_close=re.compile(r"</answer>", _I),
    nlp_points=re.compile(rf"<points\s+{_NUM}[\s,]+{_NUM}\s*>(.*?)</points>", _IS),
    nlp_points_head=re.compile(rf"<points\s+{_NUM}[\s,]+{_NUM}\s*>", _I),
    nlp_points_close=re.compile(r"</points>", _I),
    # Names are bounded to one line of reasonable length so that the scan stays linear.
    nlp_relation=re.compile(
        rf"([^\n]{{1,200}}?)\s+at\s+\({_NUM},\s*{_NUM}\)\s+is\s+{_DEGREE}occluded\s+by\s+"
        rf"([^\n]{{1,200}}?)\s+at\s+\({_NUM},\s*{_NUM}\)",
        _I,
    ),
    nlp_relations=RelationFinder(rf"\s+is\s+{_DEGREE}occluded\s+by", _I, name_max=200),
    nlp_mention=re.compile(rf"\s+at\s+\({_NUM},\s*{_NUM}\)", _I),
    mention_anywhere=False,
    strip_parts=False,
    no_think_is_target=False,
    strict_chain=True,
)

_PROTOCOL_OPTIONS = {"official": OFFICIAL, "strict": STRICT}
_SOM_PARTS: dict = {}  # filled below, once _som_part_readers is defined

_THINK_OPEN = re.compile(r"<think>", re.IGNORECASE)
_THINK_CLOSE = re.compile(r"</think>", re.IGNORECASE)
_ANY_ANSWER_OPEN = re.compile(r"<answer>", re.IGNORECASE)
_ANY_ANSWER_CLOSE = re.compile(r"</answer>", re.IGNORECASE)
# Fast path for the common answer "[1, 3]": the ints literal_eval would give.
# Leading zeros ("[01]") are a SyntaxError for literal_eval, so they take the
# slow path, as do floats, strings and anything else.
_INT_LIST = re.compile(r"\[[ \t]*(?:(?:0|[1-9]\d*)[ \t]*,[ \t]*)*(?:(?:0|[1-9]\d*)[ \t]*,?[ \t]*)?\]", re.ASCII)
_DIGITS = re.compile(r"\d+")
_DOTALL = int(re.DOTALL)  # an int: "flags & re.DOTALL" would build an enum member per call


def _block(text: str, open_re: re.Pattern, close_re: re.Pattern) -> tuple[str | None, bool]:
    """Content of the first ``open ... close`` block, as ``(.*?)`` with DOTALL finds it.

    Done with two searches instead of one lazy regex so that it is linear: the
    regex's first match is the first opening tag followed anywhere by a
    closing tag, and if the first opening tag has none, no later one has.

    Returns:
        (content or None, whether an opening tag was seen).
    """
    m = open_re.search(text)
    if m is None:
        return None, False
    c = close_re.search(text, m.end())
    if c is None:
        return None, True
    return text[m.end() : c.start()], True


def _to_text(text: Any) -> str | None:
    if isinstance(text, str):
        return text
    if isinstance(text, (bytes, bytearray)):
        return bytes(text).decode("utf-8", errors="replace")
    return None


def _chain(pairs: list[tuple[int, int]], strict: bool) -> tuple[list[int], str | None]:
    """Path (top first) from a part's relations, each ``(child, parent)``.

    The released tool takes the first child, then every parent in order,
    reverses and de-duplicates in order; it never checks that the steps link
    up. Strict demands ``child[k+1] == parent[k]`` and no repeated object.
    """
    if strict:
        for k in range(1, len(pairs)):
            if pairs[k][0] != pairs[k - 1][1]:
                return [], f"broken chain: step {k + 1} starts at {pairs[k][0]}, not {pairs[k - 1][1]}"
    chain = [pairs[0][0]] + [p for _, p in pairs]
    chain.reverse()
    if strict and len(set(chain)) != len(chain):
        return [], "object repeated in a path (cycle)"
    return list(dict.fromkeys(chain)), None


def _paths(think: str, opts: _Options, relations, mention) -> tuple[list[list[int]], str | None]:
    """Paths from the think text: split on ``Path\\d*:``, one chain per part.

    Args:
        relations: part -> list of (child, parent) ids.
        mention: part -> id of the first object mentioned, or None.
    """
    paths = []
    for part in opts.path_split.split(think):
        # Official parts are stripped, as the released tools do: it decides
        # where a relation's first name may start. Empty parts yield nothing.
        if opts.strip_parts:
            part = part.strip()
        if not part:
            continue
        pairs = relations(part)
        if pairs:
            chain, err = _chain(pairs, opts.strict_chain)
            if err:
                return [], err
            paths.append(chain)
            continue
        single = mention(part)
        if single is not None:
            paths.append([single])
    return paths, None


def _think_paths(
    text: str, no_think: list[list[int]], opts: _Options, relations, mention, out: ParsedOutput
) -> None:
    """Fill ``out.paths``/``has_think`` from the first think block; set ``out.error`` on failure.

    Args:
        no_think: the paths of an output without a (closed) think block.
    """
    think, opened = _block(text, _THINK_OPEN, _THINK_CLOSE)
    out.has_think = think is not None
    if think is None:
        out.paths = no_think
        if opened and opts.strict_chain:
            out.error = "unclosed <think>"
        # Strict without any think: answer-only output, paths [] and no error.
        return
    out.paths, err = _paths(think, opts, relations, mention)
    if err and out.error is None:
        out.error = err


_ANSWER_TAIL = re.compile(r"\]\s*</answer>", re.IGNORECASE)
_WS = re.compile(r"\s*")


def _answer_list(text: str, opts: _Options) -> str | None:
    r"""Group 1 of ``opts.som_answer.search(text)``, found in linear time.

    The regex itself rescans to the end of the line from every ``<answer>``
    (quadratic: minutes on 1 MB of ``<answer>[<answer>[...``). The same first
    match is found here with each scan done once: after an opening tag and
    optional whitespace comes ``[``; the list then ends at the first
    ``]\s*</answer>`` after it, and in the official (single-line) form no
    newline may lie between ``[`` and that ``]``. Both the next tail and the
    next newline only move forward, so each is searched for at most anew
    when a later opening tag has passed it.
    """
    one_line = not (opts.som_answer.flags & _DOTALL)
    tail = None  # the first "]\s*</answer>" at or after the current list start
    newline = None  # the first newline at or after the current list start
    for m in _ANY_ANSWER_OPEN.finditer(text):
        j = _WS.match(text, m.end()).end()
        if j >= len(text) or text[j] != "[":
            continue
        if tail is None or tail.start() <= j:
            tail = _ANSWER_TAIL.search(text, j + 1)
            if tail is None:
                return None  # no later opening tag can be closed either
        k = tail.start()
        if one_line:
            if newline is None or (newline != -1 and newline < j):
                newline = text.find("\n", j)
            if newline != -1 and newline < k:
                continue
        return text[j : k + 1]
    return None


def _som_answer(text: str, opts: _Options, out: ParsedOutput) -> None:
    s = _answer_list(text, opts)
    if s is None:
        out.error = "no <answer>[...]</answer> list"
        return
    out.has_answer = True
    try:
        if _INT_LIST.fullmatch(s):
            values: Any = [int(d) for d in _DIGITS.findall(s)]
        else:
            values = ast.literal_eval(s)
    except Exception as exc:  # SyntaxError, ValueError, MemoryError, RecursionError...
        out.error = f"answer not a literal: {type(exc).__name__}"
        return
    try:
        if opts.strict_chain and (not isinstance(values, (list, tuple)) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in values
        )):
            out.error = "answer is not a list of integers"
            return
        # Quirk: official applies int() to each element, so "3" and 3.9 become 3.
        ids = [int(v) for v in values]
    except Exception as exc:
        out.error = f"answer element not an integer: {type(exc).__name__}"
        return
    out.answer = list(dict.fromkeys(ids))


def _options(protocol: str) -> _Options:
    opts = _PROTOCOL_OPTIONS.get(protocol)
    if opts is None:
        raise ValueError(f"unknown protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
    return opts


def _has_answer(text: str) -> bool:
    return _block(text, _ANY_ANSWER_OPEN, _ANY_ANSWER_CLOSE)[0] is not None


def _finish(out: ParsedOutput) -> ParsedOutput:
    out.ok = out.error is None
    return out


def parse_som(text: Any, target: int, protocol: str = "official") -> ParsedOutput:
    """Read a SoM output: answer ids from ``<answer>``, paths from ``<think>``.

    Args:
        text: the model output (anything; non-text gives ``ok=False``).
        target: the query object, used for the official no-think rule.
        protocol: ``"official"`` or ``"strict"`` (unknown names raise ValueError).

    Returns:
        A ParsedOutput; on a failed answer ``answer == []`` and ``ok`` is False.
    """
    return _parse(text, protocol, _SOM_READ, target)


def _som_read(s: str, opts: _Options, out: ParsedOutput, target: int) -> None:
    _som_answer(s, opts, out)
    relations, mention = _SOM_PARTS[opts.name]
    # Quirk (official SoM): no think block counts as the unobstructed path [[target]].
    _think_paths(s, [[target]] if opts.no_think_is_target else [], opts, relations, mention, out)


def _som_part_readers(opts: _Options):
    """``(relations, mention)`` of one SoM part under ``opts``, made once per protocol."""
    findall, search = opts.som_relation.findall, opts.som_object.search

    def relations(part: str) -> list[tuple[int, int]]:
        return [(int(a), int(b)) for a, b in findall(part)]

    def mention(part: str) -> int | None:
        m = search(part)
        return int(m.group(1)) if m else None

    return relations, mention


_SOM_READ = _som_read
_SOM_PARTS.update({name: _som_part_readers(o) for name, o in _PROTOCOL_OPTIONS.items()})


def _parse(text: Any, protocol: str, read, *args) -> ParsedOutput:
    """What both parsers share: options, the text check, has_answer, and no exception escaping.

    ``read(s, opts, out, *args)`` fills ``out`` from the text ``s``.
    """
    opts = _PROTOCOL_OPTIONS.get(protocol) or _options(protocol)
    s = text if type(text) is str else _to_text(text)
    if s is None:
        return ParsedOutput(ok=False, error=f"output is not text ({type(text).__name__})")
    out = ParsedOutput()
    try:
        read(s, opts, out, *args)
        if not out.has_answer:  # the readers set it when they found an answer block
            out.has_answer = _has_answer(s)
    except Exception as exc:  # e.g. int() of a 5,000-digit id; never let one output stop an eval
        out = ParsedOutput(error=f"unreadable output: {type(exc).__name__}")
    return _finish(out)


def point_id(instance_map: Any, x: str | float, y: str | float, offset=(0, 0)) -> int:
    """Instance id at a predicted point; 0 (miss) outside the image or for a bad number.

    As the released tool does, the offset is added to the float coordinates
    first, then they are rounded with Python's round (half to even:
    2.5 -> 2, 3.5 -> 4); adding after rounding can differ in the last bit.
    A coordinate that is no number ("1.2.3") or infinite is a miss here;
    the released tool stops with an exception on it.
    """
    try:
        xi = round(float(x) + offset[0])
        yi = round(float(y) + offset[1])
    except (ValueError, OverflowError):
        return 0
    h, w = instance_map.shape[:2]
    if 0 <= xi < w and 0 <= yi < h:
        return int(instance_map[yi, xi])
    return 0


def _points(content: str, opts: _Options) -> list[tuple[str, str, str]]:
    r"""``opts.nlp_points.findall(content)``, found in linear time.

    As for ``_answer_list``: the regex rescans from every unclosed
    ``<points x y>`` to the end of the line. A head matches in one way only
    (no character can both end a number and start a separator), and its
    name ends at the first closing tag after it; without DOTALL a newline
    before that tag makes this head fail and the scan go on after it.
    """
    one_line = not (opts.nlp_points.flags & _DOTALL)
    found = []
    close = newline = None
    pos = 0
    while True:
        head = opts.nlp_points_head.search(content, pos)
        if head is None:
            return found
        j = head.end()
        if close is None or close.start() < j:
            close = opts.nlp_points_close.search(content, j)
            if close is None:
                return found  # no later head can be closed either
        if one_line:
            if newline is None or (newline != -1 and newline < j):
                newline = content.find("\n", j)
            if newline != -1 and newline < close.start():
                pos = j  # a head holds no newline, so the next one starts after this
                continue
        found.append((head.group(1), head.group(2), content[j : close.start()]))
        pos = close.end()


def _nlp_answer(text: str, opts: _Options, lookup, out: ParsedOutput) -> None:
    content, _ = _block(text, opts.nlp_answer_open, opts.nlp_answer_close)
    if content is None:
        out.error = "no <answer>...</answer> block"
        return
    out.has_answer = True
    ids = []
    for x, y, _name in _points(content, opts):
        try:
            out.answer_points.append((float(x), float(y)))
        except ValueError:  # "1.2.3" matches [\d\.]+ but is no number: a miss
            pass
        ids.append(lookup(x, y))
    # Misses (id 0, and negative ids of an odd map) are dropped from answers in both protocols.
    out.answer = list(dict.fromkeys(i for i in ids if i > 0))
    if not ids and opts.strict_chain and content.strip() not in ("", "[]"):
        out.error = "no <points x y>name</points> in the answer"


def parse_nlp(
    text: Any,
    target: int,
    instance_map: Any,
    offset: tuple[int, int] = (0, 0),
    protocol: str = "official",
) -> ParsedOutput:
    """Read an NLP output: points to ids through the instance map.

    Args:
        text: the model output.
        target: the query object (unused: an NLP output without think has no paths
            in both protocols; kept so that both parsers take the same arguments).
        instance_map: H x W instance ids, 0 background (a numpy array, a
            :class:`~unograsp.unobench.masks.PixelMap`, or anything ``np.asarray`` takes).
        offset: added to predicted points before rounding, e.g. (372, 0) for centre-cropped real images.
        protocol: ``"official"`` or ``"strict"``.

    Returns:
        A ParsedOutput. Official keeps misses (0) inside relation paths, as the
        released tool does; strict drops them. Answers never hold 0.
        ``points``/``hits`` count every coordinate looked up.
    """
    return nlp_reader(instance_map, offset, protocol)(text)


def nlp_reader(instance_map: Any, offset: tuple[int, int] = (0, 0),
               protocol: str = "official") -> Callable[[Any], ParsedOutput]:
    """:func:`parse_nlp` of many texts on one map: ``text -> ParsedOutput``, the map made ready once.

    The evaluator reads an image's outputs through one reader; the points the
    outputs name are looked up once per reader. A map that cannot be read as
    one makes every output ``ok=False`` ("unreadable output"), as it did alone.

    Raises:
        ValueError: an unknown protocol.
    """
    opts = _options(protocol)
    current: list[Any] = [None]  # the output being filled: the lookups count its points
    failure = None
    try:
        lookup = _map_lookup(instance_map, offset, current)
    except Exception as exc:  # a map np.asarray cannot take: each output says so (in _parse), none stops an eval
        failure = exc
    finder = opts.nlp_relations
    mention_re = opts.nlp_mention

    def relations(part: str) -> list[tuple[int, int]]:
        return [(lookup(bx, by), lookup(ox, oy)) for bx, by, ox, oy in finder.findall(part)]

    def mention(part: str) -> int | None:
        # A part with no relation names one object by its first point.
        if opts.mention_anywhere:
            m = mention_re.search(part)
            xy = m.groups() if m else None
        else:
            xy = finder.first_coords(part)
        if xy is None:
            return None
        i = lookup(*xy)
        # Official: only a hit makes a path (a miss gives nothing, not [0]).
        return i if i > 0 or not opts.mention_anywhere else None

    def read(s: str, opts: _Options, out: ParsedOutput) -> None:
        if failure is not None:
            raise failure
        current[0] = out
        _nlp_answer(s, opts, lookup, out)
        # No think block, or an empty one, gives no paths in both protocols.
        _think_paths(s, [], opts, relations, mention, out)
        if opts.strict_chain:
            out.paths = [p for p in ([i for i in path if i != 0] for path in out.paths) if p]

    return lambda text: _parse(text, protocol, read)


def _map_lookup(instance_map: Any, offset: tuple[int, int], current: list[ParsedOutput]) -> Callable[[str, str], int]:
    """``(x, y) -> id`` on one map, counting points and hits into ``current[0]``; raises if it is no map."""
    import numpy as np

    # An array, or a view that reads pixels on demand (unobench.masks.PixelMap), is used as
    # it is; anything else (nested lists...) becomes an array.
    imap = instance_map if all(hasattr(instance_map, a) for a in _MAP_ATTRS) else np.asarray(instance_map)
    if not (imap.ndim == 2 and imap.dtype.kind in "iu"):
        def lookup(x: str, y: str) -> int:
            out = current[0]
            i = point_id(imap, x, y, offset)
            out.points += 1
            out.hits += i > 0
            return i

        return lookup
    # point_id inlined for the common map: item() is the cheapest read of one pixel
    h, w = imap.shape
    item, ox, oy = imap.item, offset[0], offset[1]
    memo: dict[tuple[str, str], int] = {}  # a chain names each point twice, an image's outputs the same objects

    def lookup(x: str, y: str) -> int:
        out = current[0]
        out.points += 1
        i = memo.get((x, y))
        if i is None:
            try:
                xi, yi = round(float(x) + ox), round(float(y) + oy)
            except (ValueError, OverflowError):
                xi = yi = -1
            i = memo[x, y] = item(yi, xi) if 0 <= xi < w and 0 <= yi < h else 0
        if i > 0:
            out.hits += 1
        return i

    return lookup


_MAP_ATTRS = ("shape", "ndim", "dtype", "item")


def format_ok(text: Any) -> bool:
    """GRPO format reward test: think and answer both present and closed.

    Precisely: after stripping surrounding whitespace the text is
    ``<think>X</think>`` then only whitespace then ``<answer>Y</answer>``,
    and each of the four tags occurs exactly once (tags case-insensitive,
    X and Y anything, newlines allowed). Content is not judged here: the
    task reward does that. Non-text is not well formatted.
    """
    s = _to_text(text)
    if s is None:
        return False
    # Counting first keeps the lazy regex below linear: with one tag of each
    # kind there is nothing for it to backtrack over.
    if any(len(tag.findall(s)) != 1 for tag in _FORMAT_TAGS):
        return False
    return _FORMAT.fullmatch(s) is not None


_FORMAT_TAGS = (_THINK_OPEN, _THINK_CLOSE, _ANY_ANSWER_OPEN, _ANY_ANSWER_CLOSE)
_FORMAT = re.compile(r"\s*<think>.*?</think>\s*<answer>.*?</answer>\s*", re.IGNORECASE | re.DOTALL)
