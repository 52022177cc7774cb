"""What every reasoner receives and returns.

A reasoner answers a batch of :class:`Request` with one text per request, in
the trace format of the spec (§3). It sees the question, the image and, for
perception reasoners, the depth and the *visible* instance map: never the
ground truth, the edge table or amodal masks (the oracle alone reads those,
from the benchmark it was built with, and says so in its name).
"""

from __future__ import annotations

import dataclasses
import zlib
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from unograsp.traces import add_image_token

SETTINGS = ("som", "nlp")

# Generation budget of the model reasoners. Traces of many-path Hard queries are long: on a
# generated 200-scene bench the 99.9th percentile NLP trace is ~17k characters and the longest
# ~32k (about 10k Qwen tokens, digits are one token each); 2048 tokens cut ~1 % of the traces.
DEFAULT_MAX_NEW_TOKENS = 8192

@dataclass
class Request:
    """One question about one image.

    Attributes:
        image_id: the benchmark image id.
        image_path: the image file the model looks at (the SoM-marked image in SoM).
        question: the question text without the ``<image>`` prefix.
        target_text: how the question names the target (``object 4`` or a name).
        setting: ``som`` or ``nlp``.
        system_prompt: the system turn of the record.
        rgb: HxWx3 uint8, loaded when the reasoner asks for it.
        depth: HxW float32 metres (0 = invalid), when asked for.
        instance_map: HxW int visible instance ids (0 = background), when asked for.
        intrinsics: camera dict (fx, fy, cx, cy, width, height), when asked for.
        names: {obj_id: (name, (x, y))} of the image, when asked for (NLP names
            are part of what the user says, so perception may resolve them).
        query_object: the target id as recorded; only the oracle and the
            runner's bookkeeping use it.
    """

    image_id: int
    image_path: str
    question: str
    target_text: str
    setting: str
    system_prompt: str
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    instance_map: np.ndarray | None = None
    intrinsics: dict[str, Any] | None = None
    names: dict[int, tuple[str, tuple[int, int]]] | None = None
    query_object: int | None = None

    @property
    def human(self) -> str:
        """The human turn as recorded: ``<image>\\n`` + question."""
        return add_image_token(self.question)


@runtime_checkable
class Reasoner(Protocol):
    """The one interface: a batch of requests in, one text per request out."""

    name: str

    def reason(self, requests: list[Request]) -> list[str]:
        ...


class BaseReasoner:
    """Optional base with the bookkeeping the runner reads.

    Class attributes:
        name: registry name.
        inputs: what the runner must load into each request beyond the image path, from
            "rgb", "depth", "instance_map", "intrinsics" and "names".
        reads_answer: True only for the oracle (marks results as not a model's).
        reads_image_file: whether it opens the file at ``image_path`` (model reasoners); a caller that
            holds the image in memory (the robot loop) writes that one file only for such a reasoner.
    """

    name: ClassVar[str] = "base"
    inputs: ClassVar[frozenset[str]] = frozenset()
    reads_answer: ClassVar[bool] = False
    reads_image_file: ClassVar[bool] = True
    #: The dataclass of a reasoner's settings (one field per setting, with its default), or None.
    Settings: ClassVar[type | None] = None
    #: What ``model`` must name, for a reasoner that cannot run without one (None: it can).
    model_help: ClassVar[str | None] = None
    config: Any = None

    def configure(self, given: Mapping[str, Any]) -> Any:
        """``self.config = Settings(**given)``.

        Raises:
            UsageError: a setting the dataclass lacks (naming the valid ones), or no model where one is needed.
        """
        from unograsp.errors import UsageError

        names = [f.name for f in dataclasses.fields(self.Settings)]
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise UsageError(f"{', '.join(unknown)} does not apply to the {self.name} reasoner "
                             f"(its settings: {', '.join(names)})")
        self.config = self.Settings(**given)
        if self.model_help is not None and not getattr(self.config, "model", None):
            raise UsageError(f"the {self.name} reasoner needs --model ({self.model_help})")
        return self.config

    def reason(self, requests: list[Request]) -> list[str]:
        raise NotImplementedError

    def recorded(self) -> dict[str, Any]:
        """What :meth:`settings` records besides the config (derived values, ICL images)."""
        return {}

    def settings(self) -> dict[str, Any]:
        """The resolved settings, recorded beside the predictions: the config, then :meth:`recorded`."""
        config = dataclasses.asdict(self.config) if self.config is not None else {}
        return {**config, **self.recorded()}

    def close(self) -> None:
        """Release clients, caches or engines."""


def _fingerprint(arr: np.ndarray) -> tuple:
    """A cheap content key of an array: CRC32 of every third row and column.

    Two camera frames differ almost everywhere (depth noise), and two maps that
    differ in an object differ over more than a 3-pixel grid cell; hashing a
    ninth of the pixels keeps the key well under a millisecond at 640x480.
    """
    arr = np.asarray(arr)
    return arr.shape, arr.dtype.str, zlib.crc32(np.ascontiguousarray(arr[::3, ::3]).view(np.uint8))


class ViewCache:
    """The last ``size`` per-view analyses of a perception reasoner, least recently used dropped first.

    Keyed by the request's image id and path and by the content of its depth
    and instance map: a robot loop may send every new frame under the same id
    and path, and all queries of one view share one analysis.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[Any, Any] = OrderedDict()

    def get(self, req: Request, make: Callable[[], Any]) -> Any:
        """The cached analysis of ``req``'s view, or ``make()``'s, kept for the next query."""
        key = (req.image_id, req.image_path, _fingerprint(req.depth), _fingerprint(req.instance_map))
        hit = self._items.get(key)
        if hit is not None:
            self._items.move_to_end(key)
            return hit
        result = make()
        self._items[key] = result
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return result
