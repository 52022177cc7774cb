"""The openai and gemini reasoners against fake HTTP servers on 127.0.0.1.

The servers check the request shapes (base64 image parts, model,
temperature, thinking budget), can answer 429/500 before succeeding, and
return canned traces; the runner's cache, retries and point mapping are
exercised through `unograsp infer`.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest

from unograsp import cli

from support import SOM_ANSWER, FakeServer, drawn_bench, gemini_reply, openai_reply


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("apibench"), 6, (3, 6), (120, 160))


def _field(d, camel):
    """A field of the genai JSON, which spells nested keys in camelCase or snake_case by SDK version."""
    snake = "".join("_" + c.lower() if c.isupper() else c for c in camel)
    return d[camel] if camel in d else d[snake]


def _infer(bench, out, *extra):
    return cli.main(["infer", "--bench", str(bench), "--split", "test", "--limit", "3", "--no-progress",
                     "--out", str(out), "--set", "base_delay=0.01", *extra])


def _records(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def test_openai_request_shape_cache_and_retries(bench, tmp_path):
    with FakeServer(openai_reply(SOM_ANSWER), fail_first=[429, 500]) as srv:
        args = ["--setting", "som", "--reasoner", "openai", "--model", "fake-vlm", "--base-url", srv.url + "/v1",
                "--temperature", "0"]
        assert _infer(bench, tmp_path / "p.jsonl", *args) == 0
        # the first query needed two retries (429, then 500), every other query one call
        assert len(srv.requests) == 3 + 2
        path, body = srv.requests[-1]
        assert path == "/v1/chat/completions" and body["model"] == "fake-vlm" and body["temperature"] == 0
        assert body["max_tokens"] == 8192  # long Hard traces are not cut
        roles = [m["role"] for m in body["messages"]]
        assert roles == ["system", "user"]
        image_part, text_part = body["messages"][1]["content"]
        assert image_part["type"] == "image_url"
        head, b64 = image_part["image_url"]["url"].split(",", 1)
        assert head == "data:image/png;base64" and base64.b64decode(b64)[:4] == b"\x89PNG"
        assert text_part["type"] == "text" and "?" in text_part["text"]
        recs = _records(tmp_path / "p.jsonl")
        assert [r["model_output"] for r in recs] == [SOM_ANSWER] * 3 and all("error" not in r for r in recs)
        # the same calls again, into a new file with the same cache: no request reaches the server
        n = len(srv.requests)
        assert _infer(bench, tmp_path / "q.jsonl", *args, "--cache", str(tmp_path / "p.cache.sqlite")) == 0
        assert len(srv.requests) == n
        # sampling (temperature > 0) bypasses the cache
        assert _infer(bench, tmp_path / "r.jsonl", "--setting", "som", "--reasoner", "openai", "--model",
                      "fake-vlm", "--base-url", srv.url + "/v1", "--temperature", "0.7",
                      "--cache", str(tmp_path / "p.cache.sqlite")) == 0
        assert len(srv.requests) == n + 3
        assert srv.requests[-1][1]["temperature"] == 0.7


@pytest.mark.parametrize("spelling, code", [
    # the same server spelled otherwise (case, a trailing slash) resumes
    ("HTTP://127.0.0.1:{port}/v1/", 0),
    # another host name, even for this machine, is another server: refused
    ("http://localhost:{port}/v1", 2),
])
def test_a_resume_against_another_server_is_refused(bench, tmp_path, capsys, spelling, code):
    with FakeServer(openai_reply(SOM_ANSWER)) as srv:
        args = ["--setting", "som", "--reasoner", "openai", "--model", "m"]
        assert _infer(bench, tmp_path / "p.jsonl", *args, "--base-url", srv.url + "/v1", "--limit", "1") == 0
        port = srv.url.rsplit(":", 1)[1]
        capsys.readouterr()
        assert _infer(bench, tmp_path / "p.jsonl", *args, "--base-url", spelling.format(port=port)) == code
    if code:
        assert "base_url" in capsys.readouterr().err


def test_openai_gives_up_after_retries_and_records_a_failure(bench, tmp_path):
    # a server that keeps failing: each query becomes a counted failure, nothing crashes, and a run
    # where every record failed exits 1 (it answered nothing)
    with FakeServer(openai_reply(SOM_ANSWER), fail_first=[500] * 100) as srv:
        assert _infer(bench, tmp_path / "p.jsonl", "--setting", "som", "--reasoner", "openai", "--model", "m",
                      "--base-url", srv.url + "/v1", "--retries", "1", "--limit", "2") == 1
    recs = _records(tmp_path / "p.jsonl")
    assert len(recs) == 2 and all(r["model_output"] == "" and "500" in r["error"] for r in recs)


def test_gemini_request_shape_and_point_mapping(bench, tmp_path):
    # Gemini answers in normalised [y, x]; the record holds original pixels (160 x 120 images)
    answer = "<think>a at (500, 250) is not occluded.</think>\n<answer>[<points 500 250>a</points>]</answer>"
    with FakeServer(gemini_reply(answer), fail_first=[429]) as srv:
        assert _infer(bench, tmp_path / "g.jsonl", "--setting", "nlp", "--reasoner", "gemini",
                      "--model", "gemini-er-test", "--base-url", srv.url, "--rpm", "6000") == 0
        path, body = srv.requests[-1]
    assert path.endswith("/models/gemini-er-test:generateContent")
    gen = body["generationConfig"]
    assert gen["temperature"] == pytest.approx(0.1)
    assert _field(_field(gen, "thinkingConfig"), "thinkingBudget") == 2000
    inline = _field(body["contents"][-1]["parts"][0], "inlineData")
    assert _field(inline, "mimeType") == "image/png"
    assert base64.b64decode(inline["data"])[:4] == b"\x89PNG"
    assert "(y, x)" in body["systemInstruction"]["parts"][0]["text"]
    recs = _records(tmp_path / "g.jsonl")
    assert len(recs) == 3
    # the paper's decoding settings are recorded beside the predictions
    cfg = json.loads((tmp_path / "g.config.json").read_text())["reasoner_settings"]
    assert (cfg["temperature"], cfg["thinking_budget"], cfg["max_new_tokens"]) == (0.1, 2000, 8192)
    assert gen["maxOutputTokens"] == 8192 + 2000  # thinking does not eat the answer's budget
    # x = 250 * 160 / 1000 = 40, y = 500 * 120 / 1000 = 60
    assert recs[0]["model_output"] == ("<think>a at (40, 60) is not occluded.</think>\n"
                                       "<answer>[<points 40 60>a</points>]</answer>")


def test_gemini_icl_sends_three_examples_in_its_frame(bench, tmp_path):
    with FakeServer(gemini_reply(SOM_ANSWER)) as srv:
        assert _infer(bench, tmp_path / "g.jsonl", "--setting", "nlp", "--reasoner", "gemini", "--icl",
                      "--base-url", srv.url, "--rpm", "6000", "--limit", "1") == 0
        _, body = srv.requests[-1]
    roles = [c["role"] for c in body["contents"]]
    assert roles == ["user", "model"] * 3 + ["user"]
    # example answers were rewritten into (y, x) per mille: every coordinate is within 0..1000
    import re
    for c in body["contents"][1:6:2]:
        for a, b in re.findall(r"\((\d+), (\d+)\)", c["parts"][0]["text"]):
            assert 0 <= int(a) <= 1000 and 0 <= int(b) <= 1000
