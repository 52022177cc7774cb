"""Every registered reasoner: it constructs, its settings round-trip, and it answers a tiny request.

One table row per registered name (a new reasoner without a row fails
``test_every_registered_reasoner_has_a_row``). Model reasoners run here on
tiny real components: Qwen on the tiny offline model, the API reasoners
against local fake servers; vLLM only where it is installed with a GPU.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from contextlib import ExitStack

import pytest

from unograsp import reasoners
from unograsp.infer import build_request
from unograsp.traces import format_ok
from unograsp.unobench import UnoBench

from support import drawn_bench
from support import SOM_ANSWER, FakeServer, gemini_reply, openai_reply

HAS_HF = all(importlib.util.find_spec(m) for m in ("torch", "transformers", "torchvision"))


def _cuda() -> bool:
    if importlib.util.find_spec("torch") is None:
        return False
    import torch

    return torch.cuda.is_available()


HAS_VLLM = importlib.util.find_spec("vllm") is not None and _cuda()


def _tiny_qwen(tmp_path_factory) -> str:
    from unograsp.train.tiny_qwen import build_tiny_qwen

    return str(build_tiny_qwen(tmp_path_factory.getbasetemp() / "tiny_qwen"))


# name -> (settings builder (tmp_path_factory, fake server URL or None) -> settings, fake reply or None,
#          whether its answer must be a well-formed trace, the condition it can run under).
# Settings differ from the defaults, so a round trip that dropped one would show.
ROWS = {
    # perception only: thresholds and style are its settings
    "geometric": (lambda tpf, url: {"min_votes": 5, "style": "ratio_point", "cache_size": 8}, None, True, True),
    # perception only, the shipped model: graph draws, style and cache are its settings
    "learned": (lambda tpf, url: {"samples": 32, "style": "ratio_point", "cache_size": 8}, None, True, True),
    # reads the GT: its bench comes from the context
    "oracle": (lambda tpf, url: {"style": "ratio_point"}, None, True, True),
    # the image truth's oracle (the robot's comparison); on a bench the same GT as the oracle
    "oracle-image": (lambda tpf, url: {"style": "ratio_point"}, None, True, True),
    # the tiny offline Qwen2.5-VL: random text, so only that it answers
    "qwen": (lambda tpf, url: {"model": _tiny_qwen(tpf), "max_new_tokens": 4, "device": "cpu",
                               "dtype": "float32", "seed": 3}, None, False, HAS_HF),
    # vLLM's engine needs a GPU
    "vllm": (lambda tpf, url: {"model": _tiny_qwen(tpf), "max_new_tokens": 4, "max_model_len": 4096,
                               "gpu_memory_utilization": 0.3}, None, False, HAS_VLLM),
    # any OpenAI-compatible server: a fake one here
    "openai": (lambda tpf, url: {"model": "fake-vlm", "base_url": url + "/v1", "base_delay": 0.01, "retries": 1,
                                 "concurrency": 1}, openai_reply(SOM_ANSWER), True,
               importlib.util.find_spec("openai") is not None),
    # Gemini through google-genai, against a fake endpoint
    "gemini": (lambda tpf, url: {"model": "gemini-er-test", "base_url": url, "base_delay": 0.01, "rpm": 6000.0},
               gemini_reply(SOM_ANSWER), True, importlib.util.find_spec("google.genai") is not None),
}


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return UnoBench(drawn_bench(tmp_path_factory.mktemp("conformance"), 4, (3, 6), (96, 128)))


def test_every_registered_reasoner_has_a_row():
    # Reasoners other test modules register for their own use are not part of the package.
    shipped = {n for n in reasoners.available() if reasoners.REGISTRY[n].__module__.startswith("unograsp.")}
    assert shipped == set(ROWS)


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.skipif(not ROWS[n][3], reason=f"{n}: backend or GPU missing"))
    for n in sorted(ROWS)])
def test_construct_round_trip_and_answer(name, bench, tmp_path_factory):
    build, reply, well_formed, _ = ROWS[name]
    context = {"bench": str(bench.root), "split": "test", "setting": "som", "cache_path": None}
    with ExitStack() as stack:
        url = stack.enter_context(FakeServer(reply)).url if reply is not None else None
        settings = build(tmp_path_factory, url)
        r = reasoners.make(name, context, **settings)
        stack.callback(getattr(r, "close", lambda: None))
        # the settings are one dataclass, recorded whole with what was given
        assert dataclasses.is_dataclass(r.Settings)
        recorded = r.settings()
        assert {f.name for f in dataclasses.fields(r.Settings)} <= set(recorded)
        assert all(recorded[k] == v for k, v in settings.items())
        # what was recorded builds the same reasoner again
        again = reasoners.make(name, context, **{k: v for k, v in recorded.items() if reasoners.takes(name, k)})
        stack.callback(getattr(again, "close", lambda: None))
        assert again.settings() == recorded
        # a setting it does not have is a usage error naming it
        from unograsp.errors import UsageError

        with pytest.raises(UsageError, match="no_such_setting"):
            reasoners.make(name, context, no_such_setting=1, **settings)
        # one request of the bench, loaded as `unograsp infer` loads it
        record = bench.records("test", "som")[0]
        req = build_request(bench, record, "som", frozenset(getattr(r, "inputs", frozenset())))
        (out,) = r.reason([req])
    assert isinstance(out, str)
    if well_formed:
        assert format_ok(out), out
