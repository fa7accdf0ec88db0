"""The console's wire format, sans I/O: control requests in, console events out.

A console sends JSON text frames of two kinds, ``control`` (to the running
session) and ``setup`` (before it: propose or start a participant's session)::

    {"kind": "control", "action": "repeat", "reason": "participant sneezed", "request_id": 7}
    {"kind": "setup", "action": "start", "study": "immersive-xai", "participant": "P007"}

:func:`parse_request` validates one into a :class:`ControlRequest` or a
:class:`SetupRequest` (or raises :class:`~study.errors.ControlRequestError`
naming the problem). Every frame the
server sends is a JSON object with a ``kind``; :func:`console_event` prepares a
hub event for the page (it adds, for a ``step``, the ray that min-pooling keeps
in each lidar sector, so the page draws exactly the rays the policy saw without
re-implementing :func:`study.nav.sensing.pooled_ray_index`).

Access rules are pure functions too: :func:`token_matches` (constant time) and
:func:`same_origin`, which refuses a page of another site that tries to drive a
console socket on this machine from the experimenter's browser.
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from study.console.errors import ControlRequestError
from study.nav.sensing import pooled_ray_index
from study.sansio.controls import (
    CONTROL_ACTIONS,
    MAX_TEXT_CHARS,
    NEEDS_DEVICE,
    NEEDS_NOTE,
    NEEDS_REASON,
    SETUP_ACTIONS,
    SETUP_NEEDS_REASON,
)

UNAUTHORIZED_CLOSE_CODE = 4401
"""WebSocket close code for a console without the right token (the page then asks for it)."""


@dataclass(frozen=True)
class ControlRequest:
    """One experimenter action, validated; ``request_id`` is echoed in the reply."""

    action: str
    reason: str | None = None
    note: str | None = None
    request_id: int | str | None = None
    device_id: str | None = None
    """The headset ``allow_takeover`` allows (the ``device_id`` of its takeover request)."""


@dataclass(frozen=True)
class SetupRequest:
    """Propose or start a session (study and participant as typed; None: the defaults)."""

    action: str
    study: str | None = None
    participant: str | None = None
    request_id: int | str | None = None
    reason: str | None = None
    """Why an interrupted session is aborted (``action: abort``)."""


ONLY_KINDS = 'a console may only send {"kind": "control", ...} or {"kind": "setup", ...}'


def parse_request(text: str) -> ControlRequest | SetupRequest:
    """Validate one frame from a console: a ``control`` or a ``setup`` request.

    Raises
    ------
    ControlRequestError
        The frame is not JSON, of another kind, names an unknown action, lacks a
        required reason or note, or carries over-long or mistyped fields.
    """
    message = _decode(text)
    if message.get("kind") == "setup":
        return _setup_request(message)
    return _control_request(message)


def parse_control(text: str) -> ControlRequest:
    """Validate one ``control`` frame (see :func:`parse_request`)."""
    return _control_request(_decode(text))


def _decode(text: str) -> dict[str, Any]:
    try:
        message = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ControlRequestError(f"a console frame must be JSON ({exc.msg})") from None
    if not isinstance(message, dict):
        raise ControlRequestError(ONLY_KINDS)
    return message


def _control_request(message: Mapping[str, Any]) -> ControlRequest:
    if message.get("kind") != "control":
        raise ControlRequestError(ONLY_KINDS)
    action = message.get("action")
    if action not in CONTROL_ACTIONS:
        raise ControlRequestError(
            f"unknown action {action!r}; expected one of {list(CONTROL_ACTIONS)}"
        )
    reason = _optional_text(message, "reason")
    note = _optional_text(message, "note")
    if action in NEEDS_REASON and reason is None:
        raise ControlRequestError(f"'{action}' needs a reason; it is recorded in the event log")
    if action in NEEDS_NOTE and note is None:
        raise ControlRequestError("'note' needs the note's text")
    device_id = _optional_text(message, "device_id")
    if action in NEEDS_DEVICE and device_id is None:
        raise ControlRequestError(
            f"'{action}' needs device_id: the headset to allow, as its takeover request names it"
        )
    return ControlRequest(action, reason, note, _request_id(message), device_id)


def _setup_request(message: Mapping[str, Any]) -> SetupRequest:
    action = message.get("action")
    if action not in SETUP_ACTIONS:
        raise ControlRequestError(
            f"unknown setup action {action!r}; expected one of {list(SETUP_ACTIONS)}"
        )
    participant = message.get("participant")
    if isinstance(participant, int) and not isinstance(participant, bool):
        participant = str(participant)
    fields = {**message, "participant": participant}
    reason = _optional_text(fields, "reason")
    if action in SETUP_NEEDS_REASON and reason is None:
        raise ControlRequestError(
            f"setup '{action}' needs a reason; it is recorded in the participant's event log"
        )
    return SetupRequest(
        action,
        _optional_text(fields, "study"),
        _optional_text(fields, "participant"),
        _request_id(message),
        reason,
    )


def _request_id(message: Mapping[str, Any]) -> int | str | None:
    request_id = message.get("request_id")
    if request_id is not None and (
        isinstance(request_id, bool) or not isinstance(request_id, int | str)
    ):
        raise ControlRequestError("request_id must be an integer or a text")
    return request_id


def _optional_text(message: Mapping[str, Any], key: str) -> str | None:
    value = message.get(key)
    if value is None:
        return None
    if not isinstance(value, str):
        raise ControlRequestError(f"{key} must be a text, got {type(value).__name__}")
    value = value.strip()
    if len(value) > MAX_TEXT_CHARS:
        raise ControlRequestError(f"{key} is longer than {MAX_TEXT_CHARS} characters; shorten it")
    return value or None


def control_reply(
    request: ControlRequest | SetupRequest | None,
    *,
    ok: bool,
    error: str | None = None,
    proposal: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The frame answering one request (``setup_result`` with the ``proposal`` for setup)."""
    reply: dict[str, Any] = {
        "kind": "setup_result" if isinstance(request, SetupRequest) else "control_result",
        "request_id": request.request_id if request else None,
        "action": request.action if request else None,
        "ok": ok,
        "error": error,
    }
    if isinstance(request, SetupRequest):
        reply["proposal"] = dict(proposal) if proposal is not None else None
    return reply


def console_event(event: Mapping[str, Any]) -> dict[str, Any]:
    """A hub event as sent to the page; a ``step`` with a full scan gains ``sector_rays``.

    ``sector_rays[k] = [ray index, distance]`` is the ray min-pooling keeps in
    sector ``k``; the page colours it by ``g_star[k]``.
    """
    prepared = dict(event)
    if prepared.get("kind") == "step":
        distances = prepared.get("distances")
        g_star = prepared.get("g_star")
        if isinstance(distances, list) and isinstance(g_star, list) and distances and g_star:
            prepared["sector_rays"] = sector_rays(distances, len(g_star))
    return prepared


def sector_rays(distances: list[float], sectors: int) -> list[list[float]]:
    """Per sector, ``[ray index, distance]`` of the ray that min-pooling keeps."""
    scan = np.asarray(distances, dtype=float)
    if scan.ndim != 1 or scan.size % sectors:
        return []
    rays = pooled_ray_index(scan, sectors)
    return [[int(ray), float(scan[ray])] for ray in rays]


def token_matches(expected: str, given: str | None) -> bool:
    """Whether a console presented the console token (constant time)."""
    return given is not None and hmac.compare_digest(expected.encode(), given.encode())


def same_origin(origin: str | None, host: str | None) -> bool:
    """Whether a browser's ``Origin`` header names the server it talks to.

    A request without an ``Origin`` (not from a browser page) passes; a page
    served by another site is refused, whatever token or cookie it carries.
    """
    if origin is None:
        return True
    if host is None:
        return False
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()
