"""Gemini (Robotics-ER) through google-genai, set up as in the paper.

Temperature 0.1, thinking budget 2000. Gemini points are ``[y, x]``
normalised to 0..1000: the system prompt says so, ICL answers are mapped
into that frame and the model's points are mapped back to original pixels.
The paper's model id ``gemini-robotics-er-1.5-preview`` has been retired
upstream in favour of newer ER versions, so the id is a setting.
"""

from __future__ import annotations

import mimetypes
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from unograsp.errors import require
from unograsp.reasoners import register
from unograsp.reasoners.api import APIReasonerMixin, APISettings, api_key, is_loopback
from unograsp.reasoners.base import DEFAULT_MAX_NEW_TOKENS, BaseReasoner, Request
from unograsp.reasoners.frames import check_frame, frame_maps
from unograsp.reasoners.icl import Example, cache_prompt, conversation, image_size
from unograsp.reasoners.frames import GEMINI_NOTE, map_points

DEFAULT_MODEL = "gemini-robotics-er-1.5-preview"  # the paper's; retired upstream, pass a current ER id


@dataclass(frozen=True)
class GeminiSettings(APISettings):
    """Settings of the Gemini reasoner (and the shared API ones, with Gemini's slower pacing).

    Attributes:
        model: model id (default the paper's, retired upstream).
        base_url: API endpoint override (tests point it at a local server).
        api_key_env: environment variable with the key (default GEMINI_API_KEY, then GOOGLE_API_KEY).
        temperature, thinking_budget, max_new_tokens: decoding (0.1 and 2000 as in the paper; 8192 new tokens).
        point_frame: ``yx1000`` (Gemini's own) or ``pixels``.
    """

    rpm: float | None = 10.0
    concurrency: int = 2
    base_delay: float = 2.0
    model: str = DEFAULT_MODEL
    base_url: str | None = None
    api_key_env: str = "GEMINI_API_KEY"
    temperature: float = 0.1
    thinking_budget: int = 2000
    max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS
    point_frame: str = "yx1000"


@register("gemini")
class GeminiReasoner(APIReasonerMixin, BaseReasoner):
    """Gemini through google-genai.

    Args:
        examples: ICL examples, as for the openai reasoner.
        **settings: fields of :class:`GeminiSettings`.
    """

    name = "gemini"
    Settings = GeminiSettings

    def __init__(self, examples: list[Example] | None = None, **settings: Any) -> None:
        c = self.configure(settings)
        genai = require("google.genai", "gemini")
        self._types = require("google.genai.types", "gemini")
        c = self.config = replace(c, point_frame=check_frame(c.point_frame))
        self._init_api(examples)
        # Google's endpoint refuses every request without a key: say so before any work. A local
        # endpoint (a proxy, a test server) may not need one.
        key = api_key((c.api_key_env, "GOOGLE_API_KEY"), explicit=c.api_key_env != "GEMINI_API_KEY",
                      needed=not is_loopback(c.base_url), reasoner="gemini") or "local-endpoint"
        t = self._types
        # One attempt per call: backoff and rate limits are ours, shared with the other APIs.
        http = t.HttpOptions(base_url=c.base_url, timeout=int(float(c.timeout) * 1000),
                             retry_options=t.HttpRetryOptions(attempts=1))
        self._client = genai.Client(api_key=key, http_options=http)

    def _to_model(self, path: str):
        return frame_maps(self.config.point_frame, image_size(path))[0]

    def _conversation(self, request: Request):
        note = GEMINI_NOTE if self.config.point_frame == "yx1000" else ""
        return conversation(request, self.examples, self._to_model, system_suffix=note)

    def contents(self, request: Request) -> tuple[str, list[Any]]:
        """The system instruction and the genai contents of one request."""
        t = self._types
        system, turns = self._conversation(request)
        contents = []
        for turn in turns:
            parts = []
            for p in turn["content"]:
                if p["type"] == "image":
                    mime = mimetypes.guess_type(p["path"])[0] or "image/png"
                    parts.append(t.Part.from_bytes(data=Path(p["path"]).read_bytes(), mime_type=mime))
                else:
                    parts.append(t.Part.from_text(text=p["text"]))
            contents.append(t.Content(role="model" if turn["role"] == "assistant" else "user", parts=parts))
        return system, contents

    def _cache_prompt(self, request: Request):
        system, turns = self._conversation(request)
        c = self.config
        return cache_prompt(system, turns, thinking_budget=c.thinking_budget, max_tokens=c.max_new_tokens,
                            frame=c.point_frame)

    def _call(self, request: Request) -> str:
        t, c = self._types, self.config
        system, contents = self.contents(request)
        config = t.GenerateContentConfig(
            system_instruction=system, temperature=c.temperature,
            max_output_tokens=c.max_new_tokens + c.thinking_budget,
            thinking_config=t.ThinkingConfig(thinking_budget=c.thinking_budget))
        resp = self._client.models.generate_content(model=c.model, contents=contents, config=config)
        text = resp.text or ""
        back = frame_maps(c.point_frame, image_size(request.image_path))[1]
        return map_points(text, back)
