"""The one writer and parser of <think>/<answer> text (spec §3 and §5), both protocols."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unograsp.evaluation.evaluate import evaluate
from unograsp.query import target_query
from unograsp.traces import (
    NLP_SYSTEM_PROMPT,
    STYLES,
    format_ok,
    human_turn,
    nlp_reader,
    parse_nlp,
    parse_som,
    question,
    som_system_prompt,
    write_nlp,
    write_som,
)
from unograsp.traces import parse as parse_mod

# ---------------------------------------------------------------- prompts (spec §3, byte-exact)

SOM_BASE = (
    "You are an assistant for robotic grasp planning. When asked which object must be removed first to "
    "grasp a specific object:\n\n- If the target object is not occluded, return the target object's ID "
    "itself.\n- If the object has one occlusion path, reason step-by-step along that path and end with the "
    "top-most object that must be removed first.\n- If the object has multiple occlusion paths, reason "
    "step-by-step for each path separately. In the <answer>...</answer> tag, output ALL distinct top-most "
    "objects as a JSON list.\n\nUse <think>...</think> tags for your reasoning, and put ONLY the final "
    "object IDs in <answer>...</answer>."
)
NLP_PROMPT = (
    "You are an assistant specialized in robotic grasp planning based on occlusion reasoning. When asked "
    "which object must be removed first to grasp a specific target object in a single image:\n\n- If the "
    "target object is not occluded, return the target object's name/description and its coordinates.\n- "
    "If the target object has one occlusion path, reason step-by-step along that path, include the "
    "occlusion ratio for each occlusion relation when available, and end with the top-most object that "
    "must be removed first. Each reasoning step must reference objects with explicit (x,y) coordinates.\n"
    "- If the target object has multiple occlusion paths, reason step by step for each path separately, "
    "and include all distinct top-most occluding objects in the final answer.\n- All reasoning must be "
    "enclosed within a single pair of <think>...</think> tags.\n- The final answer must be enclosed in "
    "<answer>...</answer> tags and formatted strictly as:\n  <answer>[<points x y>object name</points>, "
    "...]</answer>\n"
)
RATIO_POINT = ("include the occlusion ratio and contact point using (x,y) coordinates for each occlusion "
               "relation when available")
INSERTS = [
    # the base form is unchanged
    ("none", None),
    ("ratio_only", "include the occlusion ratio for each occlusion relation when available"),
    ("degree_only", "describe each occlusion using natural-language severity terms such as slightly, "
                    "partially, mostly, or heavily"),
    ("point_only", "include the contact point using (x,y) coordinates for each occlusion relation when available"),
    ("ratio_point", RATIO_POINT),
    # the short variant shares the ratio_point prompt
    ("ratio_point_short", RATIO_POINT),
]


@pytest.mark.parametrize("style, insert", INSERTS)
def test_som_system_prompt_is_byte_exact(style, insert):
    anchor = "reason step-by-step along that path and end with the "
    expected = SOM_BASE if insert is None else SOM_BASE.replace(
        anchor, f"reason step-by-step along that path, {insert}, and end with the ")
    assert som_system_prompt(style) == expected
    assert som_system_prompt(style) != SOM_BASE or style == "none"


def test_nlp_prompt_and_turns():
    # the NLP prompt ends with a newline; the human turn is "<image>\n" + question
    assert NLP_SYSTEM_PROMPT == NLP_PROMPT
    assert question("object 4", 4) == "To grasp object 4, which object is on top of it?"
    assert human_turn("the {red} mug", 0) == "<image>\nWhich object must be removed first to grasp the {red} mug?"
    with pytest.raises(ValueError):
        som_system_prompt("fancy")


# ---------------------------------------------------------------- writers (spec §3)

# Stapler chain: 2 under 4 (34%, contact (10, 20)), 4 under 5 (7%, contact (3, 4)).
CHAIN = [[5, 4, 2]]
REL = {(2, 4): (0.34, (10, 20)), (4, 5): (0.07, (3, 4))}
TOP = " Object 5 is not occluded.</think>\n<answer>[5]</answer>"
WRITE_CASES = [
    # plain relations
    ("none", "Object 2 is occluded by object 4. Object 4 is occluded by object 5."),
    # ratio as %.0f
    ("ratio_only", "Object 2 is occluded by object 4 with the occlusion ratio of 34%. "
                   "Object 4 is occluded by object 5 with the occlusion ratio of 7%."),
    # severity words from spec §1 thresholds
    ("degree_only", "Object 2 is partially occluded by object 4. Object 4 is slightly occluded by object 5."),
    # contact point as (x, y)
    ("point_only", "Object 2 is occluded by object 4 at the contact point (10, 20). "
                   "Object 4 is occluded by object 5 at the contact point (3, 4)."),
    # point, then ratio
    ("ratio_point", "Object 2 is occluded by object 4 at the contact point (10, 20) with the occlusion ratio of 34%. "
                    "Object 4 is occluded by object 5 at the contact point (3, 4) with the occlusion ratio of 7%."),
    # short form: ratio first, then the point
    ("ratio_point_short", "Object 2 is occluded by object 4 with 34% occlusion at (10, 20). "
                          "Object 4 is occluded by object 5 with 7% occlusion at (3, 4)."),
]


@pytest.mark.parametrize("style, steps", WRITE_CASES)
def test_write_som_step_sentences(style, steps):
    assert write_som(CHAIN, REL, style) == "<think>" + steps + TOP


WRITE_SHAPES = [
    # unobstructed target
    ([[1]], None, "<think>Object 1 is not occluded.</think>\n<answer>[1]</answer>"),
    # two paths: "PathK: " prefixes joined by one space, sorted JSON answer
    ([[7, 3], [6, 3]], None, "<think>Path1: Object 3 is occluded by object 7. Object 7 is not occluded. "
                             "Path2: Object 3 is occluded by object 6. Object 6 is not occluded.</think>\n"
                             "<answer>[6, 7]</answer>"),
    # %.0f rounds half to even on exact binary halves: 12.5 -> 12, 37.5 -> 38
    ([[4, 2]], {(2, 4): (0.125, None)}, "<think>Object 2 is occluded by object 4 with the occlusion ratio of 12%. "
                                        "Object 4 is not occluded.</think>\n<answer>[4]</answer>"),
    ([[4, 2]], {(2, 4): (0.375, None)}, "<think>Object 2 is occluded by object 4 with the occlusion ratio of 38%. "
                                        "Object 4 is not occluded.</think>\n<answer>[4]</answer>"),
]


@pytest.mark.parametrize("paths, rel, expected", WRITE_SHAPES)
def test_write_som_shapes(paths, rel, expected):
    assert write_som(paths, rel, "ratio_only" if rel else "none") == expected


def test_write_som_answer_only_and_errors():
    # the answer-only variant is the bare answer line
    assert write_som([[6, 3], [7, 3]], think=False) == "<answer>[6, 7]</answer>"
    with pytest.raises(ValueError):
        write_som([], None)


NAMES = {2: ("blue stapler", (10, 11)), 4: ("red propeller", (30, 12)), 5: ("toy gun", (50, 13))}


def test_write_nlp():
    text = write_nlp(CHAIN, REL, NAMES)
    assert text == ("<think>blue stapler at (10, 11) is occluded by red propeller at (30, 12) with the occlusion "
                    "ratio of 34%. red propeller at (30, 12) is occluded by toy gun at (50, 13) with the occlusion "
                    "ratio of 7%. toy gun at (50, 13) is not occluded.</think>\n"
                    "<answer>[<points 50 13>toy gun</points>]</answer>")
    # unobstructed: the target names itself
    assert write_nlp([[2]], None, NAMES, think=False) == "<answer>[<points 10 11>blue stapler</points>]</answer>"


# ---------------------------------------------------------------- official quirks vs strict (spec §5)

LOWER_PATHS = ("<think>path1: Object 2 is occluded by object 4. Object 4 is not occluded. "
               "path2: Object 2 is occluded by object 5. Object 5 is not occluded.</think>\n<answer>[4, 5]</answer>")
DEGREE = ("<think>Object 2 is mostly occluded by object 4. Object 4 is not occluded.</think>\n"
          "<answer>[4]</answer>")
SOM_QUIRKS = [
    # Path\d*: is case-sensitive in official: "path1:" does not split, so both relations form one chain
    (LOWER_PATHS, 2, ([4, 5], [[5, 4, 2]], True), ([4, 5], [[4, 2], [5, 2]], True)),
    # no think block: official reads [[target]], strict reads no paths
    ("<answer>[4]</answer>", 2, ([4], [[2]], True), ([4], [], True)),
    # the degree style is no relation for official, only a mention of object 2
    (DEGREE, 2, ([4], [[2]], True), ([4], [[4, 2]], True)),
    # an answer list over two lines is rejected by official (no DOTALL), read by strict
    ("<think>Object 3 is occluded by object 1.</think>\n<answer>[1,\n 3]</answer>", 3,
     ([], [[1, 3]], False), ([1, 3], [[1, 3]], True)),
    # official int()s each element, strict wants integers
    ('<answer>["3", 4.0]</answer>', 9, ([3, 4], [[9]], True), ([], [], False)),
    # relations that do not link up: official chains them blindly, strict reports a broken chain
    # (keeping the answer it read; the strict evaluator scores a failed output as empty)
    ("<think>Object 2 is occluded by object 4. Object 6 is occluded by object 7.</think><answer>[7]</answer>", 2,
     ([7], [[7, 4, 2]], True), ([7], [], False)),
    # tags are case-insensitive in both
    ("<THINK>Object 1 is not occluded.</THINK><ANSWER>[1]</ANSWER>", 1, ([1], [[1]], True), ([1], [[1]], True)),
    # an answer that is no literal is a failure with an empty answer in both
    ("<think>Object 1 is not occluded.</think><answer>[one]</answer>", 1, ([], [[1]], False), ([], [[1]], False)),
    # official: any whitespace run between the words around the ids, newlines included
    ("<think>Object  3\nis occluded by object\t5. Object 5 is not occluded.</think><answer>[5]</answer>", 3,
     ([5], [[5, 3]], True), ([5], [[5, 3]], True)),
    # official is case-sensitive on "Object"/"object": the lower-case relation is no relation, and the
    # part's first "Object N" (here 4) is its single-object path
    ("<think>object 3 is occluded by Object 4.</think><answer>[4]</answer>", 3,
     ([4], [[4]], True), ([4], [[4, 3]], True)),
    # an empty think block gives no paths (not [[target]]) in both
    ("<think>  </think><answer>[2]</answer>", 2, ([2], [], True), ([2], [], True)),
    # a repeated relation: official chains it, and the de-duplication keeps the first place of each id
    ("<think>Object 2 is occluded by object 4. Object 2 is occluded by object 4.</think><answer>[4]</answer>", 2,
     ([4], [[4, 2]], True), ([4], [], False)),
]


@pytest.mark.parametrize("text, target, official, strict", SOM_QUIRKS)
def test_som_quirks_official_and_strict(text, target, official, strict):
    for protocol, (answer, paths, ok) in (("official", official), ("strict", strict)):
        out = parse_som(text, target, protocol)
        assert (sorted(out.answer), sorted(out.paths), out.ok) == (answer, sorted(paths), ok), protocol
        assert out.ok == (out.error is None)


def _strip_map():
    # 1 x 12 map, object k at column k for k = 1..10; columns 0 and 11 are background
    imap = np.zeros((4, 12), dtype=np.int32)
    imap[:, 1:11] = np.arange(1, 11)
    return imap


NLP_QUIRKS = [
    # a relation point on background stays as 0 inside the official path, strict drops it;
    # the answer's miss (11, 0) is dropped by both
    ("<think>mug at (2, 0) is occluded by box at (0, 0) with the occlusion ratio of 5%. box at (0, 0) is "
     "occluded by can at (7, 1) with the occlusion ratio of 9%. can at (7, 1) is not occluded.</think>\n"
     "<answer>[<points 7 1>can</points>, <points 11 0>air</points>]</answer>", 2, (0, 0),
     ([7], [[7, 0, 2]], True), ([7], [[7, 2]], True)),
    # coordinates round half to even: 2.5 -> 2 and 3.5 -> 4 (both protocols)
    ("<think>a at (3.5, 0) is occluded by b at (2.5, 0). b at (2.5, 0) is not occluded.</think>"
     "<answer>[<points 2.5 0>b</points>, <points 4.5 1>c</points>]</answer>", 4, (0, 0),
     ([2, 4], [[2, 4]], True), ([2, 4], [[2, 4]], True)),
    # the real-image crop offset moves points before the lookup (no think: no paths in both)
    ("<answer>[<points 0 0>x</points>]</answer>", 1, (3, 0), ([3], [], True), ([3], [], True)),
    # the offset is added before rounding: 1.4999999999999998 + 2 is the float 3.5, which rounds to 4
    ("<answer>[<points 1.4999999999999998 0>x</points>]</answer>", 1, (2, 0), ([4], [], True), ([4], [], True)),
    # no think block: no paths in both protocols (unlike SoM's official [[target]])
    ("<answer>[<points 5 0>x</points>]</answer>", 9, (0, 0), ([5], [], True), ([5], [], True)),
    # an empty think block: no paths either
    ("<think> \n </think><answer>[<points 5 0>x</points>]</answer>", 9, (0, 0), ([5], [], True), ([5], [], True)),
    # the degree style and "x, y" points are read by strict only; official's part without relation
    # reads its first "at (x, y)", object 3
    ("<think>a at (3, 0) is heavily occluded by b at (6, 0).</think><answer>[<points 6, 0>b</points>]</answer>", 3,
     (0, 0), ([], [[3]], True), ([6], [[6, 3]], True)),
    # answer tags and points are case-insensitive in both
    ("<ANSWER>[<POINTS 5 0>x</Points>]</Answer>", 9, (0, 0), ([5], [], True), ([5], [], True)),
    # official: a part without relation counts only when its first point hits an object; on the
    # background (0, 0) it gives no path at all (strict: no path after dropping the miss)
    ("<think>mug at (0, 0) is not occluded.</think><answer>[]</answer>", 2, (0, 0), ([], [], True), ([], [], True)),
    # official: that first "at (x, y)" is case-sensitive and may sit inside a word ("cat (4, 0)");
    # "AT (6, 0)" is skipped. Strict wants whitespace before a case-insensitive "at".
    ("<think>the cat (4, 0) sits. lid AT (6, 0) is not occluded.</think><answer>[]</answer>", 2, (0, 0),
     ([], [[4]], True), ([], [[6]], True)),
    # official relations are case-insensitive ("AT", "IS OCCLUDED BY")
    ("<think>a AT (2, 0) IS OCCLUDED BY b at (5, 0).</think><answer>[<points 5 0>b</points>]</answer>", 2, (0, 0),
     ([5], [[5, 2]], True), ([5], [[5, 2]], True)),
    # a point split over two lines inside <points ...> matches (\s+), a name over two lines does not
    ("<answer>[<points 5\n0>x</points>, <points 6 0>two\nlines</points>]</answer>", 9, (0, 0),
     ([5], [], True), ([5, 6], [], True)),
    # relations that do not link up: official chains child0, then every parent (reversed, de-duplicated)
    ("<think>a at (2, 0) is occluded by b at (4, 0). c at (7, 0) is occluded by d at (8, 0).</think>"
     "<answer>[<points 8 0>d</points>]</answer>", 2, (0, 0), ([8], [[8, 4, 2]], True), ([8], [], False)),
    # a stripped part decides where a name may start: "  at (2, 0) ..." after "Path1:" is no relation
    # (its name would be empty), so the part names object 2 alone
    ("<think>Path1:  at (2, 0) is occluded by b at (4, 0).</think><answer>[]</answer>", 2, (0, 0),
     ([], [[2]], True), ([], [[4, 2]], True)),
    # a coordinate that is no number ("1.2.3") is a miss (the released tool stops with an exception here)
    ("<answer>[<points 1.2.3 0>x</points>, <points 3 0>y</points>]</answer>", 9, (0, 0),
     ([3], [], True), ([3], [], True)),
    # a negative id in an odd map is no answer (only ids > 0 are objects)
    ("<answer>[<points 0 3>x</points>]</answer>", 9, (0, 0), ([], [], True), ([], [], True)),
]


def _strip_map_with_negative():
    imap = _strip_map()
    imap[3, 0] = -1
    return imap


@pytest.mark.parametrize("text, target, offset, official, strict", NLP_QUIRKS)
def test_nlp_quirks_official_and_strict(text, target, offset, official, strict):
    for protocol, (answer, paths, ok) in (("official", official), ("strict", strict)):
        out = parse_nlp(text, target, _strip_map_with_negative(), offset=offset, protocol=protocol)
        assert (sorted(out.answer), sorted(out.paths), out.ok) == (answer, sorted(paths), ok), protocol


# (text, expected (points, hits)): every coordinate looked up is counted, as the released tool's summary
NLP_POINT_COUNTS = [
    # two answer points, one on the background
    ("<answer>[<points 3 0>a</points>, <points 0 0>b</points>]</answer>", (2, 1)),
    # a relation counts both ends; the part without relation counts its one mention, a miss here
    ("<think>a at (2, 0) is occluded by b at (11, 0). Path2: c at (0, 0) is here.</think>", (3, 1)),
    # no think and no answer: nothing read
    ("nothing", (0, 0)),
]


@pytest.mark.parametrize("text, counts", NLP_POINT_COUNTS)
def test_nlp_point_counts(text, counts):
    out = parse_nlp(text, 1, _strip_map())
    assert (out.points, out.hits) == counts


@pytest.mark.parametrize("imap, protocol", [
    (_strip_map(), "official"),  # the common int map, points memoised across the reader's texts
    (_strip_map(), "strict"),
    (_strip_map().astype(np.float32), "official"),  # not an int map: the point_id path
    ([[0, 1], [2]], "official"),  # no map at all (ragged): every output says it could not be read
])
def test_one_reader_reads_many_texts_as_each_alone(imap, protocol):
    texts = [text for text, _ in NLP_POINT_COUNTS] + [text for text, *_ in NLP_QUIRKS] + [None, b"<answer></answer>"]
    shared = nlp_reader(imap, protocol=protocol)
    got = [shared(text) for text in texts + texts]  # the second round reads points the memo has seen
    alone = [nlp_reader(imap, protocol=protocol)(text) for text in texts + texts]
    assert got == alone
    if isinstance(imap, list):
        assert all(not out.ok for out in got) and "unreadable output" in got[0].error
    with pytest.raises(ValueError):
        nlp_reader(imap, protocol="lenient")


def test_epsilon_f1_of_a_perfect_match():
    # One perfect query through the evaluator: official gives 2PR/(P+R+e) with P = R = 1/(1+e)
    # in floats, as the released tools compute it (the exact value is 0.999999985000000125...),
    # strict exactly 1.
    gt = [{"image_id": 1, "query_object": 2, "occlusion_paths": [[4, 2]], "top_objects": [4],
           "new_difficulty": "Easy"}]
    preds = [{"image_id": 1, "query_object": 2, "model_output": write_som([[4, 2]])}]
    e = Fraction(1, 10**8)
    p = 1 / (1 + e)
    exact = 2 * p * p / (2 * p + e)
    official = evaluate(gt, preds, "som", "official")["groups"]["Easy"]
    p_float = 1 / (1 + 1e-8)
    assert official["SR-F1"] == 2 * p_float * p_float / (p_float + p_float + 1e-8)
    assert abs(official["SR-F1"] - float(exact)) < 3e-16
    assert repr(official["SR-F1"]).startswith("0.99999998")
    assert evaluate(gt, preds, "som", "strict")["groups"]["Easy"]["SR-F1"] == 1.0


# ---------------------------------------------------------------- round trip (hypothesis)


@st.composite
def dags(draw):
    # Node i may be obstructed only by nodes above it in id: acyclic by construction.
    n = draw(st.integers(1, 7))
    adj = {i: sorted(draw(st.sets(st.integers(i + 1, n), max_size=3)) if i < n else []) for i in range(1, n + 1)}
    rel = {}
    for b, obs in adj.items():
        for o in obs:
            rel[(b, o)] = (draw(st.floats(0.01, 1.0)), (draw(st.integers(0, 639)), draw(st.integers(0, 479))))
    return adj, rel


@settings(max_examples=60, deadline=None)
@given(dags())
def test_round_trip_all_targets_styles_and_settings(graph):
    adj, rel = graph
    n = len(adj)
    imap = np.zeros((8, 8 * (n + 1)), dtype=np.int32)
    names = {}
    for i in adj:
        imap[:, 8 * i:8 * i + 8] = i
        names[i] = (f"object named {chr(96 + i)}", (8 * i + 3, 4))
    for t in adj:
        q = target_query(adj, t)
        want_paths, want_tops = sorted(list(p) for p in q.paths), list(q.tops)
        for style in STYLES:
            text = write_som(q.paths, rel, style)
            for protocol in ("official", "strict"):
                out = parse_som(text, t, protocol)
                assert out.ok and sorted(out.answer) == want_tops
                # official cannot read the degree style (spec §5), everything else comes back whole
                if not (protocol == "official" and style == "degree_only"):
                    assert sorted(out.paths) == want_paths, (style, protocol, text)
        text = write_nlp(q.paths, rel, names)
        for protocol in ("official", "strict"):
            out = parse_nlp(text, t, imap, protocol=protocol)
            assert out.ok and sorted(out.answer) == want_tops
            assert sorted(out.paths) == want_paths, (protocol, text)
            assert format_ok(text)


# ---------------------------------------------------------------- format_ok

FORMAT_CASES = [
    # the canonical shape
    ("<think>x</think>\n<answer>[1]</answer>", True),
    # whitespace around and between, tags in any case, newlines inside
    ("  <THINK>a\nb</Think>  \n\n<answer>[1,\n2]</ANSWER>\n", True),
    # no think
    ("<answer>[1]</answer>", False),
    # think never closed
    ("<think>x<answer>[1]</answer>", False),
    # answer before think
    ("<answer>[1]</answer><think>x</think>", False),
    # text between the blocks
    ("<think>x</think> so: <answer>[1]</answer>", False),
    # a second answer
    ("<think>x</think><answer>[1]</answer><answer>[2]</answer>", False),
    # trailing text after the answer
    ("<think>x</think><answer>[1]</answer> done", False),
    # not text at all
    (None, False),
]


@pytest.mark.parametrize("text, ok", FORMAT_CASES)
def test_format_ok(text, ok):
    assert format_ok(text) is ok


# ---------------------------------------------------------------- junk never breaks a parser

MB = 1 << 20
JUNK = [
    # unclosed answer openings: a plain regex search rescans the line from each
    "<answer>[" * (MB // 9) + "]</answer>",
    # unclosed points in a closed answer
    "<answer>" + "<points 1 2>" * (MB // 12) + "</answer>",
    # relation fragments that never complete, inside a think block
    "<think>" + "a at (1, 2) is occluded by " * (MB // 27) + "</think>",
    # one huge line of words and a relation phrase at the end
    "<think>" + "a " * (MB // 2) + " at (1, 2) is occluded by</think>",
    # one whitespace run: a regex starting with \s+ rescans it from each of its positions
    "<think>Path1:" + " \t" * (MB // 2) + "x</think>",
    # random bytes, decoded with replacement
    bytes(np.random.default_rng(0).integers(0, 256, MB, dtype=np.uint8)),
]


@pytest.mark.parametrize("junk", JUNK, ids=["answers", "points", "relations", "words", "spaces", "bytes"])
def test_one_megabyte_of_junk_is_a_clean_result(junk):
    imap = _strip_map()
    for protocol in ("official", "strict"):
        for out in (parse_som(junk, 1, protocol), parse_nlp(junk, 1, imap, protocol=protocol)):
            assert out.ok == (out.error is None)
            assert all(isinstance(i, int) for i in out.answer)
    assert format_ok(junk) is False


@pytest.mark.parametrize("value", [None, 42, ["<answer>[1]</answer>"]])
def test_non_text_is_not_ok(value):
    # anything that is not text is a failure, never an exception
    assert parse_som(value, 1).ok is False
    assert parse_nlp(value, 1, _strip_map(), protocol="strict").ok is False


# ---------------------------------------------------------------- linear scanners equal the spec's regexes

_TOKENS = {
    "answer": ["<answer>", "</answer>", "<ANSWER>", "[", "]", " ", "\n", "1", ",", "x", "\t"],
    "points": ["<points ", "<POINTS ", "<points\n", "1", ".", "2", " ", ",", ">", "</points>", "</Points>", "\n", "a"],
    "relations": [" at (1, 2)", " AT (3,4)", "at (5, 6)", "\nat (7, 8)", "\n\n", " is occluded by",
                  " is mostly occluded by", "  ", "\n",
                  "x", "y ", "(", ")", ",", "\t", " occluded by", "n" * 97, "m" * 101 + " "],
}


def _texts(kind):
    return st.lists(st.sampled_from(_TOKENS[kind]), max_size=14).map("".join)


@settings(max_examples=400, deadline=None)
@given(_texts("answer"), _texts("points"), _texts("relations"))
def test_linear_scanners_match_the_reference_regexes(answer_text, points_text, relation_text):
    for opts in (parse_mod.OFFICIAL, parse_mod.STRICT):
        m = opts.som_answer.search(answer_text)
        assert parse_mod._answer_list(answer_text, opts) == (m.group(1) if m else None)
        assert parse_mod._points(points_text, opts) == opts.nlp_points.findall(points_text)
        ref = [(a[1], a[2], a[4], a[5]) for a in opts.nlp_relation.findall(relation_text)]
        assert opts.nlp_relations.findall(relation_text) == ref
        if not opts.mention_anywhere:  # official searches its mention regex as it is
            m = opts.nlp_mention.search(relation_text)
            assert opts.nlp_relations.first_coords(relation_text) == (m.groups() if m else None)
