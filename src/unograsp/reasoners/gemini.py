"""Gemini (Robotics-ER) through google-genai, set up as in the paper.

Temperature 0.1, thinking budget 2000. Gemini points are ``[y, x]``
normalised to 0..1000: the system prompt says so, ICL answers are mapped
into that frame and the model's points are mapped back to original pixels.
The paper's model id ``gemini-robotics-er-1.5-preview`` has been retired
upstream in favour of newer ER versions, so the id is a setting.
"""

from __future__ import annotations

import mimetypes
from pathlib import Path
from typing import Any

from unograsp.errors import require
from unograsp.reasoners import register
from unograsp.reasoners.api import APIReasonerMixin, api_key, is_loopback
from unograsp.reasoners.base import DEFAULT_MAX_NEW_TOKENS, BaseReasoner, Request
from unograsp.reasoners.frames import check_frame, frame_maps
from unograsp.reasoners.icl import Example, cache_prompt, conversation, image_size
from unograsp.reasoners.prompts import GEMINI_NOTE, map_points

DEFAULT_MODEL = "gemini-robotics-er-1.5-preview"  # the paper's; retired upstream, pass a current ER id


@register("gemini")
class GeminiReasoner(APIReasonerMixin, BaseReasoner):
    """Gemini through google-genai.

    Args:
        model: model id (default the paper's, retired upstream).
        base_url: API endpoint override (tests point it at a local server).
        api_key_env: environment variable with the key (default GEMINI_API_KEY, then GOOGLE_API_KEY).
        temperature, thinking_budget, max_new_tokens: decoding (0.1 and 2000 as in the paper; 8192 new tokens).
        point_frame: ``yx1000`` (Gemini's own) or ``pixels``.
        rpm, retries, concurrency, timeout, cache_path, examples: as for the openai reasoner.
    """

    name = "gemini"

    def __init__(self, model: str = DEFAULT_MODEL, base_url: str | None = None, api_key_env: str = "GEMINI_API_KEY",
                 temperature: float = 0.1, thinking_budget: int = 2000, max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS,
                 point_frame: str = "yx1000", rpm: float = 10.0, retries: int = 5, concurrency: int = 2,
                 timeout: float = 600.0, base_delay: float = 2.0, cache_path: str | None = None,
                 examples: list[Example] | None = None) -> None:
        genai = require("google.genai", "gemini")
        self._types = require("google.genai.types", "gemini")
        self.model, self.base_url, self.api_key_env = model, base_url, api_key_env
        self.temperature, self.thinking_budget = float(temperature), int(thinking_budget)
        self.max_new_tokens = int(max_new_tokens)
        self.point_frame = check_frame(point_frame)
        self._init_api(rpm, retries, concurrency, timeout, base_delay, examples, cache_path)
        # Google's endpoint refuses every request without a key: say so before any work. A local
        # endpoint (a proxy, a test server) may not need one.
        key = api_key((api_key_env, "GOOGLE_API_KEY"), explicit=api_key_env != "GEMINI_API_KEY",
                      needed=not is_loopback(base_url), reasoner="gemini") or "local-endpoint"
        t = self._types
        # One attempt per call: backoff and rate limits are ours, shared with the other APIs.
        http = t.HttpOptions(base_url=base_url, timeout=int(self.timeout * 1000),
                             retry_options=t.HttpRetryOptions(attempts=1))
        self._client = genai.Client(api_key=key, http_options=http)

    def settings(self) -> dict[str, Any]:
        return {"model": self.model, "base_url": self.base_url, "api_key_env": self.api_key_env,
                "temperature": self.temperature, "thinking_budget": self.thinking_budget,
                "max_new_tokens": self.max_new_tokens, "point_frame": self.point_frame, "rpm": self.rpm,
                "retries": self.retries, "concurrency": self.concurrency, "cache_path": self.cache_path,
                "icl": [e.image_path for e in self.examples]}

    def _to_model(self, path: str):
        return frame_maps(self.point_frame, image_size(path))[0]

    def _conversation(self, request: Request):
        note = GEMINI_NOTE if self.point_frame == "yx1000" else ""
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
        return cache_prompt(system, turns, thinking_budget=self.thinking_budget,
                            max_tokens=self.max_new_tokens, frame=self.point_frame)

    def _call(self, request: Request) -> str:
        t = self._types
        system, contents = self.contents(request)
        config = t.GenerateContentConfig(
            system_instruction=system, temperature=self.temperature,
            max_output_tokens=self.max_new_tokens + self.thinking_budget,
            thinking_config=t.ThinkingConfig(thinking_budget=self.thinking_budget))
        resp = self._client.models.generate_content(model=self.model, contents=contents, config=config)
        text = resp.text or ""
        back = frame_maps(self.point_frame, image_size(request.image_path))[1]
        return map_points(text, back)
