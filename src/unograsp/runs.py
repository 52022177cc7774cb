"""What every resumable command shares: its identity, its lock, its files and its log.

A resumable command (``generate``, ``build``, ``infer``, ``robot run``)
writes into an output that a later run of the same command continues. Four
things keep that honest, one home each:

* :func:`fingerprint` and :func:`check_resume`: the identity of a run is
  everything its results depend on (content hashes of its inputs, its
  options, its reasoners' settings, the package version). A resume whose
  identity differs is refused naming what differs; ``--restart`` starts over.
* :class:`OutputLock`: one writer per output (an exclusive ``fcntl`` lock);
  a second one is refused naming the holder's pid.
* :func:`write_bytes_atomic` and friends: a file is written under a
  temporary name and renamed, so a crash or a full disk never leaves a
  half-written file under its real name.
* :class:`JsonlLog`: an append-only JSONL log, flushed and fsynced per
  record. On reading, a last line without its newline (a write cut short)
  is cut off, and a complete line that is not a record (a damaged middle
  line) is skipped and counted, so only its work is redone.

And two guards for names and paths that come from input files:
:func:`safe_name` (an id that becomes a file name) and :func:`inside` (a
path read from a record must stay inside its folder).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import unicodedata
from pathlib import Path
from typing import Any, Callable, Iterable

from unograsp.errors import UsageError

#: errno values that mean "no room to write": a full disk, a quota, a file size limit (ulimit -f).
NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})

# ----------------------------------------------------------------- names and paths

MAX_NAME = 200  # bytes; file systems allow 255, and a suffix is often added


def safe_name(name: Any, what: str) -> str:
    """``name`` when it can be a file name on its own; otherwise a UsageError naming ``what``.

    Refused: anything but a non-empty string, a path separator (``/`` or
    ``\\``), ``..``, ``:`` (Windows drives and streams), a leading dot
    (hidden files, ``.`` itself), control characters and names over
    :data:`MAX_NAME` bytes.
    """
    if not isinstance(name, str) or not name:
        raise UsageError(f"{what}: {name!r} is not a usable name (a non-empty string)")
    why = None
    if "/" in name or "\\" in name:
        why = "holds a path separator"
    elif ".." in name:
        why = "holds '..'"
    elif ":" in name:
        why = "holds ':'"
    elif name.startswith("."):
        why = "starts with '.'"
    elif any(unicodedata.category(ch).startswith("C") for ch in name):
        why = "holds a control character"
    elif len(name.encode("utf-8", "surrogatepass")) > MAX_NAME:
        why = f"is longer than {MAX_NAME} bytes"
    if why:
        raise UsageError(f"{what}: {name[:80]!r} {why}; it cannot be a file name")
    return name


#: Folders whose symbolic links the user trusts (``--follow-links``), os.pathsep-separated; kept in the
#: environment so that worker processes inherit it.
FOLLOW_LINKS_ENV = "UNOGRASP_FOLLOW_LINKS"


def trust_links(root: str | os.PathLike) -> None:
    """Trust the symbolic links under ``root`` (``--follow-links``): :func:`inside` then follows them out of it."""
    old = [p for p in os.environ.get(FOLLOW_LINKS_ENV, "").split(os.pathsep) if p]
    os.environ[FOLLOW_LINKS_ENV] = os.pathsep.join([*old, str(Path(root).resolve())])


def _links_trusted(base: Path) -> bool:
    for t in os.environ.get(FOLLOW_LINKS_ENV, "").split(os.pathsep):
        if t and (base == Path(t) or Path(t) in base.parents):
            return True
    return False


def inside(root: str | os.PathLike, rel: Any, what: str) -> Path:
    """``root / rel`` resolved, when it stays inside ``root``; otherwise a UsageError naming ``what``.

    ``rel`` comes from an input file (a bench record's image, a scene's file
    list, a suite's scene): an absolute path, ``..`` or a symbolic link that
    leads out of ``root`` is refused, so no file outside it is read (or sent
    to a model server). A symbolic link is followed out of ``root`` only when
    the user trusts the links there (:func:`trust_links`, ``--follow-links``).
    """
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise UsageError(f"{what}: {rel!r} is not a relative path")
    base = Path(root).resolve()
    p = Path(rel)
    if p.is_absolute():
        raise UsageError(f"{what}: {rel!r} is an absolute path; paths in it must stay inside {root}")
    if any(len(part.encode("utf-8", "surrogateescape")) > 255 for part in p.parts):
        raise UsageError(f"{what}: {rel[:60]!r}... holds a name longer than a file system allows (255 bytes)")
    try:
        full = (base / p).resolve()
    except OSError as exc:  # a loop of links, a path too long for the system
        raise UsageError(f"{what}: {rel[:60]!r} cannot be resolved ({exc.strerror or exc})") from None
    if full != base and base not in full.parents:
        lexical = Path(os.path.normpath(base / p))
        if lexical != base and base not in lexical.parents:
            raise UsageError(f"{what}: {rel!r} leads outside {root}")
        # Inside by name, outside through a symbolic link: one the user made (an image folder on another
        # disk), or one that came with a cloned folder and points at a private file. Refused unless trusted.
        if not _links_trusted(base):
            raise UsageError(f"{what}: {rel!r} leads outside {root} through a symbolic link; if you made that "
                             f"link, pass --follow-links to trust the links in {root}")
    return full


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)  # a hard link is the same file under another name
    except OSError:
        return False


def check_disjoint(outputs: Iterable[tuple[str, Any]], inputs: Iterable[tuple[str, Any]]) -> None:
    """Refuse, before any work, an output that would overwrite or sit inside an input (or another output).

    Each entry is ``(flag, path)``; a None path is skipped. Paths are
    compared resolved (symbolic links followed, hard links by inode). An
    output overlaps an input when it is the same file or folder, lies inside
    an input folder (``robot scenarios --out SCENES/scene_000000/scene.json``),
    or is a folder that holds the input (a report folder that is emptied
    first would take the predictions in it along). Two outputs overlap the
    same way (``eval --json`` equal to ``--per-query``).

    Raises:
        UsageError: one line naming both flags and paths.
    """
    ins = [(flag, Path(p), Path(p).resolve()) for flag, p in inputs if p is not None and str(p) != ""]
    outs = [(flag, Path(p), Path(p).resolve()) for flag, p in outputs if p is not None and str(p) != ""]

    def clash(a: Path, ra: Path, b: Path, rb: Path) -> str | None:
        if ra == rb or _same_file(a, b):
            return "is"
        if rb in ra.parents:
            return "lies inside"
        if ra in rb.parents:
            return "holds"
        return None

    seen: list[tuple[str, Path, Path]] = []
    for flag, out, rout in outs:
        for kind, others in (("input", ins), ("output", seen)):
            for oflag, other, rother in others:
                how = clash(out, rout, other, rother)
                if how:
                    raise UsageError(f"{flag} {out} {how} {oflag} {other}: an output must stay apart from every "
                                     f"{kind} (never the same path, inside it or holding it); choose another {flag}")
        seen.append((flag, out, rout))


# ----------------------------------------------------------------- reading JSON

def parse_json(text: str | bytes, what: str, error: type[Exception] = UsageError) -> Any:
    """``text`` parsed as JSON; anything that is not (not UTF-8, malformed, nested beyond Python's stack)
    raises ``error`` with one line naming ``what``, never a traceback."""
    try:
        return json.loads(text)
    except UnicodeDecodeError:
        raise error(f"{what}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what}: invalid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise error(f"{what}: invalid JSON (nested too deeply)") from None


def load_json(path: str | os.PathLike, what: str | None = None, error: type[Exception] = UsageError) -> Any:
    """The JSON value of a file: the one guarded reader (:func:`parse_json`), a file that cannot be read included."""
    what = what or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{what}: cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8-sig")  # a UTF-8 BOM (some editors write one) is accepted
    except UnicodeDecodeError:
        raise error(f"{what}: not UTF-8 text") from None
    return parse_json(text, what, error)


# ----------------------------------------------------------------- identity

def file_digest(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes (hex), read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def folder_digest(path: str | os.PathLike) -> str:
    """One SHA-256 over every file under a folder (relative names and contents, in name order)."""
    root = Path(path)
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(p.relative_to(root).as_posix().encode("utf-8", "surrogateescape") + b"\0")
        h.update(file_digest(p).encode() + b"\n")
    return h.hexdigest()


def listing_digest(root: str | os.PathLike, folders: Iterable[str]) -> str:
    """One SHA-256 over the names and sizes of every file in some folders of ``root`` (contents unread).

    For inputs too large to hash on every start (a benchmark's thousands of
    images): a file added, removed or rewritten at another size changes it.
    """
    base = Path(root)
    h = hashlib.sha256()
    for folder in folders:
        d = base / folder
        if not d.is_dir():
            continue
        with os.scandir(d) as it:
            entries = sorted((e.name, e.stat().st_size) for e in it if e.is_file())
        for name, size in entries:
            h.update(f"{folder}/{name}\0{size}\n".encode("utf-8", "surrogateescape"))
    return h.hexdigest()


def value_digest(value: Any) -> str:
    """The SHA-256 of a JSON value in canonical form (sorted keys)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def normal_url(url: Any) -> Any:
    """A server URL in one spelling: scheme and host in lower case, a default port and trailing slashes dropped.

    Different hosts stay different (``127.0.0.1`` is not ``localhost``: who
    answers there is another question), so two servers never share a run.
    """
    from urllib.parse import urlsplit, urlunsplit

    if not isinstance(url, str):
        return url
    try:
        u = urlsplit(url.strip())
        port = u.port
    except ValueError:
        return url.strip()
    host = (u.hostname or "").lower()
    if ":" in host:  # an IPv6 address keeps its brackets
        host = f"[{host}]"
    scheme = u.scheme.lower()
    if port is not None and (scheme, port) not in (("http", 80), ("https", 443)):
        host = f"{host}:{port}"
    return urlunsplit((scheme, host, u.path.rstrip("/"), u.query, ""))


def settings_identity(settings: dict[str, Any], leave_out: Iterable[str] = ()) -> dict[str, Any]:
    """The part of a reasoner's settings that its answers depend on, for a run's identity.

    Keys in ``leave_out`` (rates, retries, key names) go; ``base_url`` is
    normalised (:func:`normal_url`); a ``model`` that is a file on this
    machine is recorded with its SHA-256, so a model file replaced at the
    same path is another run.
    """
    skip = set(leave_out)
    out: dict[str, Any] = {}
    for key, value in sorted(settings.items()):
        if key in skip:
            continue
        if key == "base_url":
            value = normal_url(value)
        elif key == "model" and isinstance(value, str) and value and Path(value).is_file():
            value = {"path": value, "sha256": file_digest(value)}
        out[key] = value
    return out


def fingerprint(**parts: Any) -> dict[str, Any]:
    """A run's identity: the given parts (JSON values, digests of inputs) and the package version."""
    from unograsp import __version__

    # Through JSON once, so that what is compared is what a stored identity reads back as.
    return json.loads(json.dumps({**parts, "unograsp": __version__}, sort_keys=True, default=str))


def differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """The keys whose values differ, nested keys as ``a.b`` (a key on one side only differs too)."""
    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b = old.get(k, _MISSING), new.get(k, _MISSING)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}")
    return out


_MISSING = object()


def read_identity(path: Path, key: str = "identity") -> dict[str, Any] | None:
    """The identity stored in a run's config file, None when there is no file.

    Raises:
        UsageError: the file exists but holds no readable identity (corrupt,
            or from a version before identities): a resume cannot be checked.
    """
    if not path.exists():
        return None
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise UsageError(f"{path}: unreadable ({type(exc).__name__}), so a resume cannot be checked; "
                         "pass --restart to start over") from None
    ident = raw.get(key) if isinstance(raw, dict) else None
    if not isinstance(ident, dict):
        raise UsageError(f"{path}: holds no run identity, so a resume cannot be checked; "
                         "pass --restart to start over")
    return ident


def check_resume(stored: dict[str, Any] | None, identity: dict[str, Any], where: str) -> None:
    """Refuse to continue ``where`` when its stored identity differs from this run's.

    Raises:
        UsageError: naming every part that differs.
    """
    if stored is None:
        return
    diff = differences(stored, identity)
    if diff:
        raise UsageError(f"{where} holds the results of another run ({describe_differences(stored, identity, diff)}); "
                         "rerun with the same inputs and options, use another output, or pass --restart")


def describe_differences(old: dict[str, Any], new: dict[str, Any], diff: list[str], shown: int = 3) -> str:
    """The differing keys, the shallowest first with their values (``reasoner 'geometric' -> 'learned'``).

    A user changed an option, not 18 internal settings: the top-level keys say which; deeper ones
    (the settings a changed reasoner brings along) follow by name only.
    """
    def value(d: Any, path: str) -> Any:
        for part in path.split("."):
            d = d.get(part, _MISSING) if isinstance(d, dict) else _MISSING
        return d

    order = sorted(diff, key=lambda p: (p.count("."), diff.index(p)))
    parts = []
    for path in order[:shown]:
        a, b = value(old, path), value(new, path)
        if a is _MISSING or b is _MISSING:
            parts.append(f"{path} {'added' if a is _MISSING else 'gone'}")
        elif all(isinstance(v, (str, int, float, bool, type(None))) for v in (a, b)):
            parts.append(f"{path} {_short(a)} before, {_short(b)} now")
        elif isinstance(a, list) and isinstance(b, list) and len(a) + len(b) <= 8:
            parts.append(f"{path} {_short(a)} before, {_short(b)} now")
        else:
            parts.append(path)
    rest = order[shown:]
    return "; ".join(parts) + (f"; also {', '.join(rest)}" if rest else "") + (" differ" if len(diff) > 1 else " differs")


def _short(v: Any, n: int = 40) -> str:
    text = json.dumps(v, default=str)
    return text if len(text) <= n else text[: n - 1] + "…"


# ----------------------------------------------------------------- one writer

LOCK_NAME = ".unograsp.lock"  # the lock file inside a locked folder


class OutputLock:
    """An exclusive lock on an output (a folder, or a file's sidecar ``.NAME.lock``), held while in ``with``.

    The lock file holds the holder's pid, so a second writer is refused
    naming it. ``fcntl.flock`` locks are released by the kernel when the
    holder dies, so a killed run never leaves a stale lock behind.
    """

    def __init__(self, output: str | os.PathLike, flag: str = "--out") -> None:
        out = Path(output)
        self.output, self.flag = out, flag
        self.path = out / LOCK_NAME if out.is_dir() else out.with_name(f".{out.name}.lock")
        self._fd: int | None = None

    def acquire(self) -> "OutputLock":
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
                os.close(fd)
                raise UsageError(f"{self.flag} {self.output}: another unograsp process (pid {holder}) is "
                                 "writing there; wait for it to end or choose another output") from None
            # The holder before us may have removed the file after we opened it: lock the file that is there.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)  # while still held, so no one locks a file that is about to go
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> bool:
        self.release()
        return False


# ----------------------------------------------------------------- whole files

def write_bytes_atomic(path: str | os.PathLike, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder, then rename it.

    A crash or a full disk leaves the old file (or none), never a part of
    the new one; the temporary file is removed on failure. ``durable``
    fsyncs before the rename (so a power cut cannot leave it empty either);
    many small files of one build can skip that, the rename alone keeps a
    killed process from leaving a part.
    """
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """:func:`write_bytes_atomic` for UTF-8 text."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, value: Any, **dump: Any) -> None:
    """:func:`write_bytes_atomic` for a JSON value (``dump`` goes to ``json.dumps``; indent 1 by default)."""
    dump.setdefault("indent", 1)
    write_text_atomic(path, json.dumps(value, default=str, **dump) + "\n")


def write_image_atomic(path: str | os.PathLike, image: Any, durable: bool = True) -> bool:
    """Encode ``image`` (OpenCV's BGR order) by the file name's extension and write it atomically.

    Returns False when OpenCV cannot encode it under that extension (the
    caller names the flag); a failed write raises OSError as any write does.
    """
    import cv2
    import numpy as np

    suffix = Path(path).suffix.lower() or ".png"
    try:
        ok, buf = cv2.imencode(suffix, np.ascontiguousarray(image))
    except cv2.error:
        ok = False
    if not ok:
        return False
    write_bytes_atomic(path, buf.tobytes(), durable=durable)
    return True


def write_npy_atomic(path: str | os.PathLike, array: Any) -> None:
    """:func:`write_bytes_atomic` for a ``.npy`` array (no pickles)."""
    import io

    import numpy as np

    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    write_bytes_atomic(path, buf.getvalue())


def png_ok(path: str | os.PathLike) -> bool:
    """Whether a file is a whole PNG: its signature first and its IEND chunk last (a cut-short write fails)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
            fh.seek(0, os.SEEK_END)
            if fh.tell() < 20:
                return False
            fh.seek(-12, os.SEEK_END)
            tail = fh.read(12)
    except OSError:
        return False
    return head == b"\x89PNG\r\n\x1a\n" and tail[4:8] == b"IEND"


def image_whole(path: str | os.PathLike) -> bool:
    """Whether a PNG is whole and undamaged: :func:`png_ok`, then every chunk's CRC (Pillow's verify, quiet)."""
    if not png_ok(path):
        return False
    from PIL import Image

    try:
        with Image.open(path) as im:
            im.verify()
    except Exception:  # noqa: BLE001 - any decoding complaint means the file is damaged
        return False
    return True


# ----------------------------------------------------------------- the log

def parse_object(line: bytes) -> dict | None:
    """A JSON object from one line, or None (not JSON, not UTF-8, nested beyond reason, not an object)."""
    try:
        value = json.loads(line)
    except (ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


class JsonlLog:
    """An append-only JSONL log of records, one per line, each flushed and fsynced on :meth:`append`.

    Opening reads what is there: a torn last line (no newline: a write cut
    short by a crash) is cut off the file; a complete line that ``accept``
    refuses (or that is not a JSON object) is damaged: it is skipped and
    counted in ``damaged``, and :meth:`rewrite` can drop it from the file.

    Args:
        path: the log file (made with its folder on the first append).
        accept: returns the record for a parsed line, or None to count it damaged.
        sort_keys: write records with sorted keys.
    """

    def __init__(self, path: str | os.PathLike, accept: Callable[[dict], dict | None] | None = None,
                 sort_keys: bool = False) -> None:
        self.path = Path(path)
        self.sort_keys = sort_keys
        self.records: list[dict] = []
        self.damaged = 0
        self._fh: int | None = None
        if not self.path.is_file():
            return
        data = self.path.read_bytes()
        good = pos = 0
        while (nl := data.find(b"\n", pos)) >= 0:
            line = data[pos:nl].strip()
            pos = good = nl + 1
            if not line:
                continue
            rec = parse_object(line)
            if rec is not None and accept is not None:
                rec = accept(rec)
            if rec is None:
                self.damaged += 1
            else:
                self.records.append(rec)
        if good < len(data):  # the torn tail goes now, so that appends start on a line of their own
            with self.path.open("r+b") as fh:
                fh.truncate(good)

    def _line(self, record: dict) -> str:
        return json.dumps(record, ensure_ascii=False, sort_keys=self.sort_keys) + "\n"

    def append(self, record: dict) -> None:
        """Write one record and make it durable before returning; a failed write leaves no part of it."""
        self.extend([record])

    def extend(self, records: Iterable[dict]) -> None:
        """Write several records with one write and one fsync (all durable on return, or none written)."""
        data = "".join(self._line(r) for r in records).encode("utf-8", "surrogatepass")
        if not data:
            return
        self.open()  # a raw descriptor, not a buffered file: a line that failed to go out must not go out later
        start = os.lseek(self._fh, 0, os.SEEK_END)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fh, view):]
            os.fsync(self._fh)
        except OSError:
            try:  # a full disk may have taken part of the line: cut it off, the log holds whole lines only
                os.ftruncate(self._fh, start)
            except OSError:
                pass  # a torn last line is dropped on the next reading anyway
            raise

    def rewrite(self, records: Iterable[dict]) -> None:
        """Replace the whole log with ``records`` (atomically), e.g. without its damaged lines."""
        self.close()
        records = list(records)
        write_text_atomic(self.path, "".join(self._line(r) for r in records))
        self.records, self.damaged = records, 0

    def close(self) -> None:
        if self._fh is not None:
            os.close(self._fh)
            self._fh = None

    def open(self) -> "JsonlLog":
        """Open the log for appending now, creating the file (and its folder) when there is none."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        return self

    def __enter__(self) -> "JsonlLog":
        return self.open()  # a run that ends before its first record still leaves its (empty) log

    def __exit__(self, *exc) -> bool:
        self.close()
        return False
