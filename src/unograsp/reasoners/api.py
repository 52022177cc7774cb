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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from unograsp.errors import UsageError
from unograsp.reasoners.failures import FailedOutput, RunAborted

# Connection failures in a row, with no success between them, after which the service counts as
# unreachable and the run stops (each failure is one attempt, retries included).
MAX_CONNECTION_FAILURES = 5


class BadResponse(Exception):
    """A success status whose body is not the expected JSON (a proxy's error page): retried like a 500."""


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


def _chain(exc: BaseException):
    """``exc`` and the exceptions it was raised from (clients wrap the socket error)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def is_connection_error(exc: BaseException) -> bool:
    """The server was not reached or did not answer: refused, unresolvable, reset, timed out."""
    for e in _chain(exc):
        if isinstance(e, (ConnectionError, TimeoutError)):
            return True
        names = " ".join(k.__name__.lower() for k in type(e).__mro__)
        if "connect" in names or "timeout" in names:
            return True
    return False


def is_retryable(exc: BaseException) -> bool:
    """Rate limits, server errors, bodies that are not JSON, timeouts and dropped connections are worth a retry."""
    if isinstance(exc, RunAborted):
        return False
    status = getattr(exc, "status_code", None) or getattr(exc, "code", None) or getattr(exc, "status", None)
    if isinstance(status, int):
        return status == 408 or status == 429 or status >= 500
    if isinstance(exc, (BadResponse, json.JSONDecodeError)):
        return True  # a 200 with an HTML error page in it is a server hiccup, not an answer
    name = type(exc).__name__.lower()
    return is_connection_error(exc) or any(w in name for w in ("ratelimit", "unavailable", "servererror"))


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
    raise ValueError(f"retries must be 0 or more, got {retries}")  # range(retries + 1) was empty


def is_loopback(url: str | None) -> bool:
    """Whether ``url`` points at this machine (a local server may need no key)."""
    from urllib.parse import urlparse

    host = (urlparse(url or "").hostname or "").lower()
    return host in ("localhost", "::1") or host.startswith("127.")


def api_key(env_names: tuple[str, ...], explicit: bool, needed: bool, reasoner: str) -> str | None:
    """The API key from the first set variable of ``env_names``, checked before any work.

    Args:
        env_names: variables to read, in order.
        explicit: the user named the variable (--api-key-env): unset is an error.
        needed: the endpoint needs a key (a remote server): unset is an error.
        reasoner: name for the message.

    Raises:
        UsageError: no key where one is needed.
    """
    import os

    for name in env_names:
        if os.environ.get(name):
            return os.environ[name]
    if explicit or needed:
        raise UsageError(f"the {reasoner} reasoner needs an API key: set {' or '.join(env_names)}"
                         + ("" if explicit else " (or --api-key-env NAME)"))
    return None


def file_hash(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ResponseCache:
    """sqlite map from (model, prompt, image hashes) to the answer text; thread-safe."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False, timeout=30)
            self._db.execute("CREATE TABLE IF NOT EXISTS responses "
                             "(key TEXT PRIMARY KEY, model TEXT, text TEXT, created REAL)")
            self._db.commit()
        except (OSError, sqlite3.Error) as exc:
            why = "not an sqlite database" if isinstance(exc, sqlite3.DatabaseError) and "not a database" in str(exc) \
                else str(exc)
            raise UsageError(f"--cache {path}: cannot use it as the response cache ({why}); "
                             "pass another --cache or --no-cache") from None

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
            self._check_reachable()
            self._limiter.wait()
            self.calls += 1
            try:
                text = self._call(request)
            except Exception as exc:  # noqa: BLE001 - counted, then classified by with_retries
                self._count_failure(exc)
                raise
            self._connection_failures = 0
            return text

        try:
            text = with_retries(attempt, int(c.retries), base_delay=float(c.base_delay))
        except RunAborted:
            raise
        except Exception as exc:  # noqa: BLE001 - recorded as this request's failure
            return FailedOutput(f"{type(exc).__name__}: {exc}")
        if key is not None:
            self._cache.put(key, c.model, text)
        return text

    _connection_failures: int = 0
    _unreachable: str | None = None

    def _count_failure(self, exc: BaseException) -> None:
        """Count a connection failure; MAX_CONNECTION_FAILURES in a row make the service unreachable."""
        if not is_connection_error(exc):
            self._connection_failures = 0  # the server answered, if only with an error
            return
        self._connection_failures += 1
        if self._connection_failures >= MAX_CONNECTION_FAILURES and self._unreachable is None:
            where = getattr(self.config, "base_url", None) or "its default endpoint"
            self._unreachable = (f"the {getattr(self, 'name', 'API')} server at {where} did not answer "
                                 f"{self._connection_failures} times in a row ({type(exc).__name__}: "
                                 f"{str(exc)[:120]})")
        self._check_reachable()

    def _check_reachable(self) -> None:
        if self._unreachable is not None:
            raise RunAborted(self._unreachable)

    def reason(self, requests: list[Any]) -> list[str]:
        self._check_reachable()
        workers = int(self.config.concurrency)
        if workers <= 1 or len(requests) <= 1:
            return [self._one(r) for r in requests]
        return _map_in_daemon_threads(self._one, requests, min(workers, len(requests)))

    def close(self) -> None:
        if self._cache is not None:
            self._cache.close()
            self._cache = None


def _map_in_daemon_threads(fn: Callable[[Any], Any], items: list[Any], workers: int) -> list[Any]:
    """``[fn(x) for x in items]`` on ``workers`` daemon threads, in order; the first exception is raised.

    Daemon threads, not a ThreadPoolExecutor: on Ctrl-C the main thread leaves
    at once, where an executor (and the interpreter's exit) would wait for
    every request in flight, each up to the client's timeout.
    """
    results: list[Any] = [None] * len(items)
    errors: list[BaseException] = []
    lock = threading.Lock()
    todo = iter(range(len(items)))
    finished = threading.Semaphore(0)

    def work() -> None:
        try:
            while not errors:
                with lock:
                    i = next(todo, None)
                if i is None:
                    return
                try:
                    results[i] = fn(items[i])
                except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                    errors.append(exc)
        finally:
            finished.release()

    for _ in range(workers):
        threading.Thread(target=work, daemon=True).start()
    for _ in range(workers):
        finished.acquire()  # interruptible: Ctrl-C raises here
    if errors:
        raise errors[0]
    return results
