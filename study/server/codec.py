"""Sans-I/O codec of the headset protocol: frame text in, typed messages or violations out.

``protocols/headset-protocol.md`` is the specification; the JSON Schemas in
``protocols/schemas/`` are the source of truth for message shapes and this
module validates against those very files. Nothing here touches a socket.

>>> codec = Codec(rays=4, range_m=6.0)
>>> codec.decode('{"type": "instructions_done", "seq": 2}')
InstructionsDone(seq=2)
>>> codec.decode('{"type": "heartbeat", "t": NaN}').code
'non_finite_number'

Three things keep :meth:`Codec.decode` fast enough for 24 headsets at 10 Hz:
the 360-entry lidar arrays of a ``state`` are checked by vectorised rules
read from the same schema file (``jsonschema`` alone spends about 3 ms on
them); the rest of each schema is compiled by ``fastjsonschema`` into a
quick yes/no check (:func:`fast_check`), and ``jsonschema`` runs only on a
"no", to name the violation; numbers that overflowed to infinity (``1e999``) are found
by a walk that leaves the bulk arrays to NumPy.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from enum import StrEnum
from functools import cache
from pathlib import Path
from typing import Any, Final

import fastjsonschema
import jsonschema
import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import Pose
from study.server.errors import UnsupportedSchemaError
from study.shipped import SCHEMAS

PROTOCOL_VERSION: Final = "1.3.0"
"""The protocol this server speaks (semver); see the handshake's version rule."""

SCHEMAS_DIR: Final = SCHEMAS
MAX_FRAME_BYTES: Final = 65_536
"""Largest frame the protocol allows; larger frames get ``frame_too_large``."""

TRANSPORT_LIMIT_BYTES: Final = 1_048_576
"""Frames above this are not read at all: the WebSocket is closed with 1009."""

MAX_NESTING: Final = 16
"""Deepest nesting of arrays and objects in a frame (messages need 2); deeper: ``too_deep``."""

BULK_ARRAYS: Final[Mapping[str, tuple[str, ...]]] = {"state": ("distances", "hit_ids")}
"""Per message type, the long arrays whose items are checked vectorised."""


class ErrorCode(StrEnum):
    """Codes of ``error`` messages (protocol section 8)."""

    MALFORMED_JSON = "malformed_json"
    NON_FINITE_NUMBER = "non_finite_number"
    FRAME_TOO_LARGE = "frame_too_large"
    SCHEMA_VIOLATION = "schema_violation"
    WRONG_LENGTH = "wrong_length"
    OUT_OF_RANGE = "out_of_range"
    UNKNOWN_OBJECT = "unknown_object"
    INVALID_RANKING = "invalid_ranking"
    INVALID_ANSWER = "invalid_answer"
    GOAL_MISMATCH = "goal_mismatch"
    WRONG_STATE = "wrong_state"
    WRONG_TRIAL = "wrong_trial"
    WRONG_STEP = "wrong_step"
    OUT_OF_ORDER = "out_of_order"
    SEQ_CONFLICT = "seq_conflict"  # since 1.3.0: a resent seq with other content
    POSE_MISMATCH = "pose_mismatch"  # since 1.3.0
    LIDAR_MISMATCH = "lidar_mismatch"  # since 1.3.0
    TOO_EARLY = "too_early"  # since 1.3.0: a ranking before the hold is over
    ALREADY_CONNECTED = "already_connected"
    TOO_DEEP = "too_deep"  # since 1.3.0: arrays/objects nested deeper than MAX_NESTING
    INVALID_TEXT = "invalid_text"  # since 1.3.0: a string with a lone UTF-16 surrogate
    INTERNAL_ERROR = "internal_error"


class RefusalCode(StrEnum):
    """Codes of ``refused`` messages, with the WebSocket close code each closes with."""

    BAD_TOKEN = "bad_token"
    VERSION_MISMATCH = "version_mismatch"
    HELLO_REQUIRED = "hello_required"
    NO_SESSION = "no_session"
    REPLACED = "replaced"
    TIMEOUT = "timeout"
    NOT_STARTED = "not_started"  # since 1.2.0: no session yet; connect again
    DEVICE_BUSY = "device_busy"  # since 1.3.0: another device has the session

    @property
    def close_code(self) -> int:
        return 4001 + list(RefusalCode).index(self)


@dataclass(frozen=True)
class ProtocolViolation:
    """A frame or event the server does not apply: ``code`` and a reason that says what to fix.

    ``seq`` is the offending event's sequence number when the frame had a
    readable one, ``message_type`` its ``type`` when known.
    """

    code: ErrorCode
    reason: str
    seq: int | None = None
    message_type: str | None = None


@dataclass(frozen=True)
class Hello:
    protocol_version: str
    app_version: str
    device_id: str
    token: str
    session_id: str | None = None
    participant: str | None = None
    client: ClientInfo | None = None


@dataclass(frozen=True)
class ClientInfo:
    """What runs the session (``hello.client``, since 1.3.0): ``mode`` and ``user_agent``."""

    mode: str
    user_agent: str


@dataclass(frozen=True)
class Ready:
    pass


@dataclass(frozen=True)
class Heartbeat:
    t: float
    rtt_ms: float | None = None  # the headset's last measured heartbeat round trip


@dataclass(frozen=True)
class DemographicsAnswers:
    seq: int
    answers: Mapping[str, int | str]


@dataclass(frozen=True)
class InstructionsDone:
    seq: int


@dataclass(frozen=True)
class APress:
    seq: int
    trial_id: str
    attempt: int


@dataclass(frozen=True)
class StateReport:
    """One policy step's sensing: ``distances`` (R,) in metres, ``hit_ids`` per ray (None: none)."""

    seq: int
    trial_id: str
    attempt: int
    step: int
    t: float
    pose: Pose
    goal: tuple[float, float]
    distances: NDArray[np.float64]
    hit_ids: tuple[str | None, ...]


@dataclass(frozen=True)
class RankingAnswer:
    seq: int
    trial_id: str
    attempt: int
    ranking: tuple[str, ...]
    revisions: int
    response_time_s: float


@dataclass(frozen=True)
class QuestionnaireAnswers:
    seq: int
    block: int
    answers: Mapping[str, int]


@dataclass(frozen=True)
class FreeformAnswers:
    seq: int
    answers: Mapping[str, str]


ClientMessage = (
    Hello
    | Ready
    | Heartbeat
    | DemographicsAnswers
    | InstructionsDone
    | APress
    | StateReport
    | RankingAnswer
    | QuestionnaireAnswers
    | FreeformAnswers
)
ClientEvent = (
    DemographicsAnswers
    | InstructionsDone
    | APress
    | StateReport
    | RankingAnswer
    | QuestionnaireAnswers
    | FreeformAnswers
)
"""Client messages that carry a ``seq`` and are recorded at most once."""


def _integral(value: Any) -> Any:
    """An integral JSON number (``30.0``) as the int it is (protocol 1.3.0); others unchanged."""
    return int(value) if type(value) is float and value.is_integer() else value


def _pose(d: Mapping[str, Any]) -> Pose:
    return Pose(float(d["x"]), float(d["y"]), float(d["yaw"]))


_MESSAGES: Final[Mapping[str, tuple[type, Callable[[dict[str, Any]], ClientMessage]]]] = {
    "hello": (
        Hello,
        lambda m: Hello(
            m["protocol_version"],
            m["app_version"],
            m["device_id"],
            m["token"],
            m.get("session_id"),
            m.get("participant"),
            ClientInfo(m["client"]["mode"], m["client"]["user_agent"]) if "client" in m else None,
        ),
    ),
    "ready": (Ready, lambda m: Ready()),
    "heartbeat": (
        Heartbeat,
        lambda m: Heartbeat(float(m["t"]), None if m.get("rtt_ms") is None else float(m["rtt_ms"])),
    ),
    "demographics": (
        DemographicsAnswers,
        lambda m: DemographicsAnswers(
            int(m["seq"]), {k: _integral(v) for k, v in m["answers"].items()}
        ),
    ),
    "instructions_done": (InstructionsDone, lambda m: InstructionsDone(int(m["seq"]))),
    "a_press": (APress, lambda m: APress(int(m["seq"]), m["trial_id"], int(m["attempt"]))),
    "state": (
        StateReport,
        lambda m: StateReport(
            int(m["seq"]),
            m["trial_id"],
            int(m["attempt"]),
            int(m["step"]),
            float(m["t"]),
            _pose(m["pose"]),
            (float(m["goal"]["x"]), float(m["goal"]["y"])),
            np.asarray(m["distances"], dtype=np.float64),
            tuple(m["hit_ids"]),
        ),
    ),
    "ranking": (
        RankingAnswer,
        lambda m: RankingAnswer(
            int(m["seq"]),
            m["trial_id"],
            int(m["attempt"]),
            tuple(m["ranking"]),
            int(m["revisions"]),
            float(m["response_time_s"]),
        ),
    ),
    "questionnaire": (
        QuestionnaireAnswers,
        lambda m: QuestionnaireAnswers(
            int(m["seq"]), int(m["block"]), {k: int(v) for k, v in m["answers"].items()}
        ),
    ),
    "freeform": (FreeformAnswers, lambda m: FreeformAnswers(int(m["seq"]), m["answers"])),
}
"""Every headset message type: its class, and how a validated frame becomes one."""

MESSAGE_TYPES: Final[Mapping[type, str]] = {cls: name for name, (cls, _) in _MESSAGES.items()}
"""A decoded message's class -> its wire ``type`` (the codec's table read the other way)."""


def message_type(message: ClientMessage) -> str:
    """The wire ``type`` of a decoded message (``"state"`` for a :class:`StateReport`)."""
    return MESSAGE_TYPES[type(message)]


def announced_protocol_version(text: str | bytes) -> str | None:
    """The ``protocol_version`` a frame that failed to decode as ``hello`` announces, if any.

    Lets the handshake judge the version before the schema (a newer minor's
    hello may carry fields this server does not know).
    """
    try:
        frame = json.loads(text)
    except (ValueError, RecursionError):
        return None
    if not isinstance(frame, dict) or frame.get("type") != "hello":
        return None
    version = frame.get("protocol_version")
    return version if isinstance(version, str) else None


Check = Callable[[Any], bool]
"""A yes/no validity check of one message against its schema."""

SHARED_KEYWORDS: Final = frozenset(
    {
        "type", "const", "enum", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum",
        "minLength", "maxLength", "pattern", "minItems", "maxItems", "items", "properties",
        "required", "additionalProperties", "propertyNames", "anyOf",
    }
)  # fmt: skip
"""Keywords that mean the same in draft 7 (fastjsonschema's newest) and in draft 2020-12
(the schema files', ``jsonschema``'s), ``items`` as one schema for every item."""

ANNOTATIONS: Final = frozenset({"$schema", "$id", "title", "description"})


def _subschemas(keyword: str, value: Any) -> list[tuple[str, Any]]:
    """The schemas inside one keyword's value, each with its path below the keyword's schema."""
    if keyword == "properties":
        return [(f"properties.{name}", sub) for name, sub in value.items()]
    if keyword == "anyOf":
        return [(f"anyOf[{i}]", sub) for i, sub in enumerate(value)]
    if keyword in ("items", "propertyNames", "additionalProperties"):
        return [(keyword, value)]
    return []


def _refuse_unshared_keywords(schema: Any, where: str) -> None:
    """Raise :class:`UnsupportedSchemaError` for a keyword outside :data:`SHARED_KEYWORDS`.

    fastjsonschema would read a draft 2020-12 keyword it does not know (say
    ``dependentRequired``) as no rule at all, so the fast check would pass what
    ``jsonschema`` refuses: a schema change must not weaken the check unseen.
    """
    if isinstance(schema, bool):
        return
    for keyword, value in schema.items():
        if keyword in ANNOTATIONS:
            continue
        if keyword not in SHARED_KEYWORDS or (keyword == "items" and isinstance(value, list)):
            raise UnsupportedSchemaError(
                f"{where or '<schema>'}: keyword {keyword!r} is not among those draft 7 and "
                f"draft 2020-12 read alike ({sorted(SHARED_KEYWORDS)}); the codec's fast check "
                "cannot take it"
            )
        for path, sub in _subschemas(keyword, value):
            _refuse_unshared_keywords(sub, f"{where}.{path}".lstrip("."))


def fast_check(schema: Mapping[str, Any]) -> Check:
    """A quick yes/no check of ``schema`` (fastjsonschema); ``jsonschema`` stays the authority.

    Defaults are not filled in and formats not asserted, as ``jsonschema`` does.
    """
    _refuse_unshared_keywords(schema, "")
    validate = fastjsonschema.compile(dict(schema), use_default=False, use_formats=False)
    invalid = fastjsonschema.JsonSchemaValueException

    def check(instance: Any) -> bool:
        try:
            validate(instance)
        except invalid:
            return False
        return True

    return check


@dataclass(frozen=True)
class _Checker:
    """A message type's validator, with the bulk arrays' items split off."""

    validator: jsonschema.protocols.Validator
    fast: Check
    bulk: Mapping[str, Callable[[list[Any]], str | None]]


@cache
def load_schemas(
    folder: Path = SCHEMAS_DIR, directions: tuple[str, ...] = ("headset", "server")
) -> Mapping[str, Mapping[str, dict[str, Any]]]:
    """Every schema file, checked: ``{"headset": {type: schema}, "server": {type: schema}}``.

    ``folder`` and ``directions`` name another set laid out the same way (the
    console's wire format: ``schemas/console``, ``("events", "requests")``).
    """
    schemas: dict[str, dict[str, dict[str, Any]]] = {}
    for direction in directions:
        schemas[direction] = {}
        for path in sorted((folder / direction).glob("*.json")):
            schema = json.loads(path.read_text(encoding="utf-8"))
            jsonschema.Draft202012Validator.check_schema(schema)
            schemas[direction][path.stem] = schema
    return schemas


@cache
def server_validator(message_type: str) -> jsonschema.protocols.Validator:
    """The validator of one server -> headset message type (tests check every outgoing one)."""
    return jsonschema.Draft202012Validator(load_schemas()["server"][message_type])


def _checkers() -> dict[str, _Checker]:
    checkers = {}
    for message_type, schema in load_schemas()["headset"].items():
        reduced = copy.deepcopy(schema)
        bulk = {}
        for name in BULK_ARRAYS.get(message_type, ()):
            bulk[name] = _item_checker(name, reduced["properties"][name].pop("items"))
        checkers[message_type] = _Checker(
            jsonschema.Draft202012Validator(reduced), fast_check(reduced), bulk
        )
    assert set(checkers) == set(_MESSAGES), "every schema file needs a builder and back"
    return checkers


_NUMBER_TYPES = frozenset({int, float})
_ID_TYPES = frozenset({str, type(None)})


def _item_checker(name: str, items: Mapping[str, Any]) -> Callable[[list[Any]], str | None]:
    """A vectorised check of an array's items for the few item schemas bulk arrays use."""
    kind = items.get("type")
    assert set(items) <= {"type", "minimum"}, f"bulk item keyword not supported: {items}"
    if kind == "number":
        minimum = items.get("minimum", -math.inf)

        def numbers(values: list[Any]) -> str | None:
            if not set(map(type, values)) <= _NUMBER_TYPES:
                return f"{name} must hold numbers only"
            if values and min(values) < minimum:
                return f"{name} must be >= {minimum}, got {min(values)}"
            return None

        return numbers
    assert kind == ["string", "null"], f"bulk item type not supported: {kind}"

    def strings(values: list[Any]) -> str | None:
        if not set(map(type, values)) <= _ID_TYPES:
            return f"{name} must hold strings or null only"
        return None

    return strings


class _NonFiniteError(ValueError):
    pass


def _reject_constant(literal: str) -> float:
    raise _NonFiniteError(literal)


_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")
"""A ``\\uD800``-``\\uDFFF`` escape: a surrogate, lone unless it pairs with the next one."""


def _may_hold_surrogates(frame: str) -> bool:
    """Whether a frame's text can decode to a string with a lone surrogate (cheap pre-check)."""
    if _SURROGATE_ESCAPE.search(frame):
        return True
    return not frame.isascii() and not _encodable(frame)


def _encodable(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


_FLOAT_MAX = float(np.finfo(np.float64).max)


def _find_unacceptable(
    data: Any, skip: tuple[str, ...] = (), *, text: bool = True
) -> tuple[ErrorCode, str] | None:
    """The first value the server cannot take, as (code, path), or None; no recursion.

    Nesting deeper than :data:`MAX_NESTING` is ``too_deep``; a number float64
    cannot hold (``1e999`` parses to inf, ``10**400`` is an int) is
    ``non_finite_number``; with ``text``, a string or key holding a lone
    surrogate (not UTF-8 encodable, so it can be neither recorded nor
    answered) is ``invalid_text``. Top-level keys in ``skip`` (the bulk
    arrays) are left out: their items are checked vectorised after conversion.
    """
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, path, depth = stack.pop()
        kind = type(value)
        if kind is float:
            if not math.isfinite(value):
                return ErrorCode.NON_FINITE_NUMBER, path
        elif kind is int:
            if abs(value) > _FLOAT_MAX:
                return ErrorCode.NON_FINITE_NUMBER, path
        elif kind is str:
            if text and not _encodable(value):
                return ErrorCode.INVALID_TEXT, path
        elif kind is dict or kind is list:
            if depth >= MAX_NESTING:
                return ErrorCode.TOO_DEEP, path
            if kind is dict:
                items = [
                    (item, f"{path}.{key}" if path else key, depth + 1)
                    for key, item in value.items()
                    if not (depth == 0 and key in skip)
                ]
                if text:
                    bad_key = next((k for k in value if not _encodable(k)), None)
                    if bad_key is not None:
                        return ErrorCode.INVALID_TEXT, f"{path}.{bad_key!r}".lstrip(".")
            else:
                items = [(item, f"{path}[{i}]", depth + 1) for i, item in enumerate(value)]
            stack.extend(reversed(items))
    return None


INT64_RANGE: Final = range(-(2**63), 2**63)
"""Integers the recorder (int64 columns) can hold; every protocol integer is far inside."""


def _beyond_int64(message: ClientMessage) -> str | None:
    """The first integer field (or integer answer) outside :data:`INT64_RANGE`, if any.

    JSON integers have no size limit and an integral number like ``1e308`` is
    an integer too (protocol 1.3.0), so ``revisions: 1e308`` would otherwise
    reach the recorder and fail there.
    """
    for f in fields(message):
        value = getattr(message, f.name)
        if type(value) is int and value not in INT64_RANGE:
            return f"'{f.name}' ({value:.3g})"
        if isinstance(value, Mapping):
            for key, item in value.items():
                if type(item) is int and item not in INT64_RANGE:
                    return f"'{f.name}.{key}' ({item:.3g})"
    return None


def _explain(code: ErrorCode, path: str) -> tuple[ErrorCode, str]:
    """A violation found by :func:`_find_unacceptable` with a reason that says what to fix."""
    where = path or "<message>"
    if code is ErrorCode.TOO_DEEP:
        return code, (
            f"'{where}' nests arrays or objects deeper than {MAX_NESTING} levels; "
            "no protocol message nests more than 2"
        )
    if code is ErrorCode.INVALID_TEXT:
        return code, (
            f"'{where}' holds a lone UTF-16 surrogate (e.g. \\ud800 without its pair), "
            "which is not Unicode text; send characters outside the BMP as a surrogate pair "
            "or as UTF-8"
        )
    return code, f"'{where}' is not finite"


def _schema_reason(error: jsonschema.ValidationError) -> str:
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    return f"at '{where.lstrip('.') or '<message>'}': {error.message}"


class Codec:
    """Decode headset frames into typed messages, checking everything a frame alone can show.

    Parameters
    ----------
    rays, range_m
        The lidar every ``state`` must match (``lidar_rays`` entries within ``[0, range_m]``).
    max_frame_bytes
        The protocol's frame limit.

    What needs the session (object ids, the current trial, sequence order,
    the token) is checked by :mod:`study.server.session`.
    """

    def __init__(
        self, *, rays: int, range_m: float, max_frame_bytes: int = MAX_FRAME_BYTES
    ) -> None:
        self.rays = rays
        self.range_m = range_m
        self.max_frame_bytes = max_frame_bytes
        self._checkers = _checkers()

    def decode(self, frame: str | bytes) -> ClientMessage | ProtocolViolation:
        """One frame -> a message, or the first :class:`ProtocolViolation` found in it."""
        if isinstance(frame, bytes):
            return ProtocolViolation(
                ErrorCode.MALFORMED_JSON, "binary frame; send JSON as a WebSocket text frame"
            )
        size = len(frame.encode("utf-8")) if len(frame) * 4 > self.max_frame_bytes else len(frame)
        if size > self.max_frame_bytes:
            return ProtocolViolation(
                ErrorCode.FRAME_TOO_LARGE,
                f"frame of {size} bytes exceeds the limit of {self.max_frame_bytes}",
            )
        try:
            data = json.loads(frame, parse_constant=_reject_constant)
        except _NonFiniteError as exc:
            return ProtocolViolation(
                ErrorCode.NON_FINITE_NUMBER, f"{exc} is not a JSON number; send finite numbers"
            )
        except RecursionError:
            return ProtocolViolation(
                ErrorCode.TOO_DEEP,
                f"arrays or objects nested deeper than {MAX_NESTING} levels; "
                "no protocol message nests more than 2",
            )
        except ValueError as exc:
            return ProtocolViolation(ErrorCode.MALFORMED_JSON, f"not valid JSON ({exc})")
        if not isinstance(data, dict):
            return ProtocolViolation(
                ErrorCode.MALFORMED_JSON, f"expected a JSON object, got {type(data).__name__}"
            )
        raw_seq = data.get("seq")
        seq = (
            int(raw_seq)
            if type(raw_seq) is int or (type(raw_seq) is float and raw_seq.is_integer())
            else None
        )
        message_type = data.get("type")
        checker = self._checkers.get(message_type) if isinstance(message_type, str) else None
        if checker is None:
            return ProtocolViolation(
                ErrorCode.SCHEMA_VIOLATION,
                f"unknown message type {message_type!r}; expected one of {sorted(self._checkers)}",
                seq,
            )
        assert isinstance(message_type, str)

        def violation(code: ErrorCode, reason: str) -> ProtocolViolation:
            return ProtocolViolation(code, f"{message_type}: {reason}", seq, message_type)

        text = _may_hold_surrogates(frame)
        problem = _find_unacceptable(data, tuple(checker.bulk), text=text)
        if problem is None and text:
            problem = next(
                (
                    (ErrorCode.INVALID_TEXT, f"{name}[{i}]")
                    for name in checker.bulk
                    if isinstance(data.get(name), list)
                    for i, item in enumerate(data[name])
                    if type(item) is str and not _encodable(item)
                ),
                None,
            )
        if problem is not None:
            return violation(*_explain(*problem))
        if not checker.fast(data):
            error = next(iter(checker.validator.iter_errors(data)), None)
            if error is not None:
                return violation(ErrorCode.SCHEMA_VIOLATION, _schema_reason(error))
        for name, check in checker.bulk.items():
            wrong_item = check(data[name])
            if wrong_item:
                return violation(ErrorCode.SCHEMA_VIOLATION, wrong_item)
        try:
            message = _MESSAGES[message_type][1](data)
        except OverflowError:
            return violation(ErrorCode.NON_FINITE_NUMBER, "a number is too large for float64")
        too_big = _beyond_int64(message)
        if too_big:
            return violation(
                ErrorCode.OUT_OF_RANGE,
                f"{too_big} is beyond the 64-bit integer range; no protocol integer is this large",
            )
        if isinstance(message, StateReport):
            return self._check_state(message, violation)
        return message

    def _check_state(
        self, state: StateReport, violation: Callable[[ErrorCode, str], ProtocolViolation]
    ) -> StateReport | ProtocolViolation:
        for name, length in (("distances", len(state.distances)), ("hit_ids", len(state.hit_ids))):
            if length != self.rays:
                return violation(
                    ErrorCode.WRONG_LENGTH, f"{name} has {length} entries, expected {self.rays}"
                )
        if not np.isfinite(state.distances).all():
            return violation(ErrorCode.NON_FINITE_NUMBER, "distances must be finite")
        largest = float(state.distances.max())
        if largest > self.range_m:
            return violation(
                ErrorCode.OUT_OF_RANGE,
                f"distance {largest} m exceeds the lidar range {self.range_m} m; "
                "a ray that hits nothing reads the range",
            )
        return state


def encode(message: Mapping[str, Any]) -> str:
    """One server message as compact JSON text (non-finite numbers are a bug, not sent)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False)
