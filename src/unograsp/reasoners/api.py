"""What the API reasoners share: a rate limit, retries with backoff, a response cache.

The cache is a local sqlite file keyed by model, the full prompt and the
hashes of the images, so a rerun (or a resumed run) never pays twice for the
same deterministic call; it is bypassed when sampling (temperature > 0).
"""

from __future__ import annotations

import hashlib
import json
import random
import sqlite3
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from unograsp.reasoners.failures import FailedOutput


class RateLimiter:
    """At most ``per_minute`` starts per minute, evenly spaced; thread-safe."""

    def __init__(self, per_minute: float | None) -> None:
        self.interval = 60.0 / per_minute if per_minute and per_minute > 0 else 0.0
        self._next = 0.0
        self._lock = threading.Lock()

    def wait(self) -> None:
        if not self.interval:
            return
        with self._lock:
            now = time.monotonic()
            start = max(now, self._next)
            self._next = start + self.interval
        if start > now:
            time.sleep(start - now)


def is_retryable(exc: BaseException) -> bool:
    """Rate limits, server errors, timeouts and dropped connections are worth a retry."""
    status = getattr(exc, "status_code", None) or getattr(exc, "code", None) or getattr(exc, "status", None)
    if isinstance(status, int):
        return status == 408 or status == 429 or status >= 500
    name = type(exc).__name__.lower()
    return any(w in name for w in ("timeout", "connection", "ratelimit", "unavailable", "servererror"))


def with_retries(fn: Callable[[], Any], retries: int, base_delay: float = 1.0, max_delay: float = 60.0,
                 sleep: Callable[[float], None] = time.sleep) -> Any:
    """Call ``fn``; on a retryable error wait base_delay * 2**k (with jitter) and try again."""
    for attempt in range(retries + 1):
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - classified below
            if attempt >= retries or not is_retryable(exc):
                raise
            delay = min(max_delay, base_delay * (2 ** attempt)) * (0.5 + random.random() / 2)
            sleep(delay)
    raise AssertionError("unreachable")


def file_hash(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ResponseCache:
    """sqlite map from (model, prompt, image hashes) to the answer text; thread-safe."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(self.path), check_same_thread=False, timeout=30)
        self._db.execute("CREATE TABLE IF NOT EXISTS responses (key TEXT PRIMARY KEY, model TEXT, text TEXT, created REAL)")
        self._db.commit()

    @staticmethod
    def key(model: str, prompt: Any, image_hashes: Iterable[str]) -> str:
        blob = json.dumps({"model": model, "prompt": prompt, "images": list(image_hashes)}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def get(self, key: str) -> str | None:
        with self._lock:
            row = self._db.execute("SELECT text FROM responses WHERE key = ?", (key,)).fetchone()
        return row[0] if row else None

    def put(self, key: str, model: str, text: str) -> None:
        with self._lock:
            self._db.execute("INSERT OR REPLACE INTO responses VALUES (?, ?, ?, ?)", (key, model, text, time.time()))
            self._db.commit()

    def close(self) -> None:
        with self._lock:
            self._db.close()


@dataclass(frozen=True)
class APISettings:
    """The settings every API reasoner shares (each reasoner's Settings extends these).

    Attributes:
        rpm: requests per minute (None or 0: no limit).
        retries: retries with exponential backoff on retryable errors.
        concurrency: requests in flight at once.
        timeout: seconds per request.
        base_delay: first backoff delay in seconds.
        cache_path: the sqlite response cache, or None.
    """

    rpm: float | None = 60.0
    retries: int = 5
    concurrency: int = 4
    timeout: float = 600.0
    base_delay: float = 1.0
    cache_path: str | None = None


class APIReasonerMixin:
    """Runs ``self._call(request) -> str`` per request with cache, rate limit, retries and threads.

    Subclasses have a ``config`` (an :class:`APISettings` with ``model`` and
    ``temperature``), call :meth:`_init_api` and implement ``_call`` and
    ``_cache_prompt(request)``.
    """

    config: Any
    _limiter: RateLimiter
    _cache: ResponseCache | None
    calls: int = 0  # requests actually sent (tests and logs read it)

    def _init_api(self, examples) -> None:
        """Rate limit, response cache and ICL examples from the config."""
        self.examples = list(examples or [])
        self._limiter = RateLimiter(self.config.rpm)
        self._cache = ResponseCache(self.config.cache_path) if self.config.cache_path else None

    def recorded(self) -> dict[str, Any]:
        return {"icl": [e.image_path for e in self.examples]}

    def _call(self, request: Any) -> str:
        raise NotImplementedError

    def _cache_prompt(self, request: Any) -> tuple[Any, list[str]]:
        raise NotImplementedError

    def _one(self, request: Any) -> str:
        c = self.config
        use_cache = self._cache is not None and not (c.temperature and c.temperature > 0)
        key = None
        if use_cache:
            prompt, images = self._cache_prompt(request)
            key = ResponseCache.key(c.model, prompt, [file_hash(p) for p in images])
            hit = self._cache.get(key)
            if hit is not None:
                return hit

        def attempt() -> str:
            self._limiter.wait()
            self.calls += 1
            return self._call(request)

        try:
            text = with_retries(attempt, int(c.retries), base_delay=float(c.base_delay))
        except Exception as exc:  # noqa: BLE001 - recorded as this request's failure
            return FailedOutput(f"{type(exc).__name__}: {exc}")
        if key is not None:
            self._cache.put(key, c.model, text)
        return text

    def reason(self, requests: list[Any]) -> list[str]:
        workers = int(self.config.concurrency)
        if workers <= 1 or len(requests) <= 1:
            return [self._one(r) for r in requests]
        with ThreadPoolExecutor(max_workers=min(workers, len(requests))) as pool:
            return list(pool.map(self._one, requests))

    def close(self) -> None:
        if self._cache is not None:
            self._cache.close()
            self._cache = None
