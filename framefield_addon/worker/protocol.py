"""The worker protocol: the request file the add-on writes, the messages the worker sends back.

No bpy and no solver import: the worker (run as a script, before it has loaded the solver) and
the add-on (``worker.job``) both use this module. docs/protocol.md describes it.

* The request is one JSON file, the worker's only argument: ``{"protocol": 1, "kind": "solve",
  ...}`` (:class:`SolveRequest`) or ``{"protocol": 1, "kind": "hexmesh", ...}``
  (:class:`HexRequest`).
* The worker writes one JSON object per line on stdout, each ``{"protocol": 1, "type": ...}``:
  :class:`Progress`, :class:`Warning`, then :class:`Done` (exit status 0) or :class:`Error`
  (exit status 1; 130 when interrupted).

Both sides refuse a version other than :data:`PROTOCOL_VERSION` with :class:`VersionMismatch`.
"""

import dataclasses
import json
from typing import ClassVar

#: bumped on any change of a message or request field
PROTOCOL_VERSION = 1


class ProtocolError(ValueError):
    """A line or a request that is not a message or request of this protocol."""


class VersionMismatch(ProtocolError):
    """The other side speaks another protocol version (an add-on and a worker of different installs)."""


@dataclasses.dataclass(frozen=True)
class Progress:
    """A stage started (``iteration`` 0) or made an iteration: ``pipeline.solve``'s progress, or a
    hex mesher stage; ``stage`` "start" is the worker's first message."""

    stage: str
    iteration: int = 0
    energy: float | None = None
    tau: float | None = None
    type: ClassVar[str] = "progress"


@dataclasses.dataclass(frozen=True)
class Warning:  # noqa: A001 - the protocol's name for it; builtins.Warning is not used here
    """A finding about the input (a ``MeshWarning``: filled holes, welded vertices, slivers)."""

    text: str
    type: ClassVar[str] = "warning"


@dataclasses.dataclass(frozen=True)
class Done:
    """The run finished and wrote its output: wall seconds, and seconds per solver stage."""

    seconds: float
    stage_seconds: dict = dataclasses.field(default_factory=dict)
    type: ClassVar[str] = "done"


@dataclasses.dataclass(frozen=True)
class Error:
    """The run failed: the exception's class name and message (the traceback goes to stderr)."""

    kind: str
    text: str
    type: ClassVar[str] = "error"

    def __str__(self):
        return f"{self.kind}: {self.text}"


#: message type -> class
MESSAGES = {cls.type: cls for cls in (Progress, Warning, Done, Error)}


def encode(message):
    """One JSON line (without the newline) for a message."""
    if type(message) not in MESSAGES.values():
        raise ProtocolError(f"not a protocol message: {message!r}")
    return json.dumps({"protocol": PROTOCOL_VERSION, "type": message.type, **dataclasses.asdict(message)})


def _check_version(data, what):
    version = data.get("protocol")
    if version != PROTOCOL_VERSION:
        raise VersionMismatch(f"{what} uses worker protocol version {version!r}, expected {PROTOCOL_VERSION} "
                              "(the add-on and its worker come from different installs: reinstall the extension)")


def _from_dict(data, key, classes, noun, what):
    """The ``noun`` of class ``classes[data[key]]`` in a decoded JSON object ``data`` (``what`` names
    its source in errors); ProtocolError for anything else (VersionMismatch for another version)."""
    if not isinstance(data, dict):
        raise ProtocolError(f"not a protocol {noun}: {what}")
    _check_version(data, what)
    cls = classes.get(data.pop(key, None))
    if cls is None:
        raise ProtocolError(f"unknown {noun} {key} in {what}; known: {', '.join(classes)}")
    data.pop("protocol")
    try:
        return cls(**data)
    except TypeError as exc:
        raise ProtocolError(f"bad {getattr(cls, key)} {noun} ({what}): {exc}") from None


def decode(line):
    """The message of one line; ProtocolError for anything else (VersionMismatch for another version)."""
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"not a JSON line: {line[:200]!r} ({exc})") from None
    return _from_dict(data, "type", MESSAGES, "message", f"the worker's line {line[:200]!r}")


@dataclasses.dataclass(frozen=True)
class SolveRequest:
    """Compute a field. ``input``: npz with ``vertices`` (n, 3) float64 and ``triangles`` (m, 3)
    int32, world space; ``output``: the field npz to write (``fieldio.save_npz``); ``options``:
    ``SolveOptions.to_dict()``; ``tet_mesh``: optional npz with ``vertices``/``tets`` to solve on
    instead of tetrahedralizing the surface; ``solver``: the folder holding the ``solver_lib``
    package to load."""

    solver: str
    input: str
    output: str
    options: dict
    tet_mesh: str | None = None
    kind: ClassVar[str] = "solve"


@dataclasses.dataclass(frozen=True)
class HexRequest:
    """Hex mesh a field. ``field``: npz with ``vertices``, ``tets``, ``rotations``; ``output``: npz
    to write with ``vertices``, ``hexes`` (VTK order), ``scaled_jacobian`` and ``report_json``;
    ``options``: ``HexOptions.to_dict()``; ``solver`` as for :class:`SolveRequest`."""

    solver: str
    field: str
    output: str
    options: dict
    kind: ClassVar[str] = "hexmesh"


#: request kind -> class
REQUESTS = {cls.kind: cls for cls in (SolveRequest, HexRequest)}


def write_request(path, request):
    """Write a request as the JSON file the worker reads."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"protocol": PROTOCOL_VERSION, "kind": request.kind, **dataclasses.asdict(request)}, fh)


def read_request(path):
    """The request in a JSON file; ProtocolError (VersionMismatch) if it is not one of this protocol."""
    with open(path, encoding="utf-8") as fh:
        try:
            data = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ProtocolError(f"{path} is not a JSON request ({exc})") from None
    return _from_dict(data, "kind", REQUESTS, "request", f"the request {path}")
