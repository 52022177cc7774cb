"""API reasoners under faults: an unreachable server stops the run, a non-JSON 200 is retried.

A scripted server on 127.0.0.1 answers each request as told: ``drop``
(close the connection without an answer), ``html`` (a 200 whose body is an
error page) or ``ok`` (a chat completion). Every request loop is bounded by
the retry count and the connection-failure limit.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from unograsp import cli
from unograsp.reasoners.api import MAX_CONNECTION_FAILURES

from support import LocalServer, QuietHandler, drawn_bench

ANSWER = "<think>Object 1 is not occluded.</think>\n<answer>[1]</answer>"


class ScriptedServer(LocalServer):
    """Answers request k with ``script[k]`` (then ``then``): "drop", "html", "html-as-json" or "ok"."""

    def __init__(self, script, then="ok", port=0):
        self.script, self.then, self.seen, self.port = list(script), then, [], port
        server = self

        class Handler(QuietHandler):
            def do_POST(self):
                self.rfile.read(int(self.headers.get("Content-Length", 0)))
                what = server.script.pop(0) if server.script else server.then
                server.seen.append(what)
                if what == "drop":
                    self.close_connection = True  # no status line at all: the client sees a dropped connection
                    return
                if what.startswith("html"):
                    body = b"<html><body>502 Bad Gateway (from a proxy)</body></html>"
                    ctype = "application/json" if what == "html-as-json" else "text/html"
                else:
                    body = json.dumps({"id": "c", "object": "chat.completion", "created": 0, "model": "m",
                                       "choices": [{"index": 0, "finish_reason": "stop",
                                                    "message": {"role": "assistant", "content": ANSWER}}]}).encode()
                    ctype = "application/json"
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        self.serve(Handler, "/v1")


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("faultbench"), 6, (3, 6), (120, 160))


def _infer(bench, out, url, *extra):
    # one request at a time, so the script's order is the queries' order
    return cli.main(["infer", "--bench", str(bench), "--setting", "som", "--reasoner", "openai", "--model", "m",
                     "--base-url", url, "--out", str(out), "--no-progress", "--no-cache", "--batch-size", "1",
                     "--set", "concurrency=1", "--set", "base_delay=0.01", *extra])


def _records(path):
    return [json.loads(x) for x in Path(path).read_text().splitlines()]


def test_a_server_that_never_answers_stops_the_run(bench, tmp_path, capsys):
    # every connection dropped: the run stops after MAX_CONNECTION_FAILURES attempts, not after
    # (retries + 1) attempts for each of the 5 queries
    with ScriptedServer([], then="drop") as srv:
        t0 = time.monotonic()
        code = _infer(bench, tmp_path / "p.jsonl", srv.url, "--retries", "10")
        seconds = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 1 and "stopped" in err and srv.url in err
    assert len(srv.seen) == MAX_CONNECTION_FAILURES and seconds < 30
    assert _records(tmp_path / "p.jsonl") == []  # the interrupted query is not recorded as failed


def test_a_server_that_goes_away_keeps_what_is_done_and_resumes(bench, tmp_path, capsys):
    # two answers, then the server is gone: two records kept, exit 1; a rerun with the server back (at its
    # address: another address is another server, refused) does the rest
    with ScriptedServer(["ok", "ok"], then="drop") as srv:
        assert _infer(bench, tmp_path / "p.jsonl", srv.url) == 1
        port = srv.httpd.server_address[1]
    recs = _records(tmp_path / "p.jsonl")
    assert [r["index"] for r in recs] == [0, 1] and all(r["model_output"] == ANSWER for r in recs)
    with ScriptedServer([], port=port) as srv:
        assert _infer(bench, tmp_path / "p.jsonl", srv.url) == 0
        n_total = len(_records(tmp_path / "p.jsonl"))
        assert len(srv.seen) == n_total - 2  # only the missing queries were asked
    assert [r["index"] for r in _records(tmp_path / "p.jsonl")] == list(range(n_total))


def test_failures_below_the_limit_do_not_stop_the_run(bench, tmp_path):
    # one short of the limit, then answers: every query succeeds
    with ScriptedServer(["drop"] * (MAX_CONNECTION_FAILURES - 1)) as srv:
        assert _infer(bench, tmp_path / "p.jsonl", srv.url, "--limit", "2") == 0
    assert [r["model_output"] for r in _records(tmp_path / "p.jsonl")] == [ANSWER] * 2


@pytest.mark.parametrize("kind", [
    "html",          # a 200 with an HTML page (text/html)
    "html-as-json",  # a 200 that says application/json but is not JSON
])
def test_a_200_that_is_not_json_is_retried_like_a_500(bench, tmp_path, kind):
    with ScriptedServer([kind]) as srv:
        assert _infer(bench, tmp_path / "p.jsonl", srv.url, "--limit", "1") == 0
        assert srv.seen == [kind, "ok"]
    rec, = _records(tmp_path / "p.jsonl")
    assert rec["model_output"] == ANSWER and "error" not in rec
