"""Any OpenAI-compatible chat server (``vllm serve``, hosted APIs) as a reasoner.

Images go as base64 ``image_url`` parts of chat completion requests. The
model's point frame is a setting (a Qwen model behind ``vllm serve`` speaks
in resized-image pixels: ``point_frame=qwen``); answers are mapped back to
original pixels before they are recorded.
"""

from __future__ import annotations

import base64
import mimetypes
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from unograsp.errors import require
from unograsp.reasoners import register
from unograsp.reasoners.api import APIReasonerMixin, APISettings, BadResponse, api_key, is_loopback
from unograsp.reasoners.base import DEFAULT_MAX_NEW_TOKENS, BaseReasoner, Request
from unograsp.reasoners.frames import check_frame, frame_maps
from unograsp.reasoners.icl import Example, cache_prompt, conversation, image_size
from unograsp.reasoners.frames import QWEN_MAX_PIXELS, QWEN_MIN_PIXELS, map_points

DEFAULT_BASE_URL = "http://localhost:8000/v1"
CONNECT_TIMEOUT_S = 10.0


def data_url(path: str | Path) -> str:
    """An image file as a ``data:`` URL."""
    mime = mimetypes.guess_type(str(path))[0] or "image/png"
    return f"data:{mime};base64,{base64.b64encode(Path(path).read_bytes()).decode()}"


@dataclass(frozen=True)
class OpenAISettings(APISettings):
    """Settings of the OpenAI-compatible reasoner (and the shared API ones).

    Attributes:
        model: the served model name (required).
        base_url: server URL; default ``$OPENAI_BASE_URL`` or http://localhost:8000/v1.
        api_key_env: environment variable with the key (a local server without auth gets "EMPTY").
        temperature, max_new_tokens: decoding (defaults 0.0 and 8192).
        point_frame: ``pixels``, ``qwen`` or ``yx1000`` (see frames.py).
        min_pixels, max_pixels: the resize bounds of the ``qwen`` frame.
    """

    model: str | None = None
    base_url: str | None = None
    api_key_env: str = "OPENAI_API_KEY"
    temperature: float = 0.0
    max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS
    point_frame: str = "pixels"
    min_pixels: int = QWEN_MIN_PIXELS
    max_pixels: int = QWEN_MAX_PIXELS


@register("openai")
class OpenAIReasoner(APIReasonerMixin, BaseReasoner):
    """Chat completions against an OpenAI-compatible server.

    Args:
        examples: ICL examples (from :func:`unograsp.reasoners.icl.select_examples`).
        **settings: fields of :class:`OpenAISettings`.
    """

    name = "openai"
    Settings = OpenAISettings
    model_help = "the served model name"

    def __init__(self, examples: list[Example] | None = None, **settings: Any) -> None:
        c = self.configure(settings)
        openai = require("openai", "openai")
        # Defaults resolved here are recorded, so the settings name the server that answered.
        c = self.config = replace(c, base_url=c.base_url or os.environ.get("OPENAI_BASE_URL") or DEFAULT_BASE_URL,
                                  point_frame=check_frame(c.point_frame))
        # A local server (vllm serve) takes any key; a remote one without a key would fail every request.
        key = api_key((c.api_key_env,), explicit=c.api_key_env != "OPENAI_API_KEY", needed=not is_loopback(c.base_url),
                      reasoner="openai")
        self._init_api(examples)
        # Our own retries and backoff: the client's would hide 429s from the rate logic.
        # A host that drops packets is found out in seconds; an answer may take the whole timeout.
        timeout = float(c.timeout)
        self._client = openai.OpenAI(base_url=c.base_url, api_key=key or "EMPTY", max_retries=0,
                                     timeout=openai.Timeout(timeout, connect=min(timeout, CONNECT_TIMEOUT_S)))

    def _to_model(self, path: str):
        c = self.config
        return frame_maps(c.point_frame, image_size(path), c.min_pixels, c.max_pixels)[0]

    def messages(self, request: Request) -> list[dict]:
        """The chat messages of one request (system, ICL turns, the query)."""
        system, turns = conversation(request, self.examples, self._to_model)
        msgs: list[dict] = [{"role": "system", "content": system}]
        for t in turns:
            parts = [{"type": "image_url", "image_url": {"url": data_url(p["path"])}} if p["type"] == "image"
                     else {"type": "text", "text": p["text"]} for p in t["content"]]
            if t["role"] == "assistant":
                msgs.append({"role": "assistant", "content": parts[0]["text"]})
            else:
                msgs.append({"role": "user", "content": parts})
        return msgs

    def _cache_prompt(self, request: Request):
        system, turns = conversation(request, self.examples, self._to_model)
        return cache_prompt(system, turns, max_tokens=self.config.max_new_tokens, frame=self.config.point_frame)

    def _call(self, request: Request) -> str:
        c = self.config
        resp = self._client.chat.completions.create(
            model=c.model, messages=self.messages(request), temperature=c.temperature, max_tokens=c.max_new_tokens)
        try:
            text = resp.choices[0].message.content or ""
        except (AttributeError, IndexError, TypeError):
            # A 200 whose body is not a chat completion (a proxy's page): a hiccup to retry, not an answer.
            raise BadResponse(f"the server's answer is not a chat completion: {str(resp)[:80]!r}") from None
        back = frame_maps(c.point_frame, image_size(request.image_path), c.min_pixels, c.max_pixels)[1]
        return map_points(text, back)
