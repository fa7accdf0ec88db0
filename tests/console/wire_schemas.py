"""The console wire format's JSON Schemas (``protocols/schemas/console/``), for the tests.

:func:`check_event` validates one server -> console frame against the schema of
its ``kind`` (a kind without a schema is an error too), :func:`check_request`
one console -> server frame. The schemas refer to the headset protocol's
(``urn:xvr:headset-protocol:1:...``) for what a console event shares with a
headset message (a ``trial`` is the headset's ``trial`` message), so the
registry holds both.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema
from referencing import Registry, Resource

from study.sansio.codec import load_schemas

CONSOLE_SCHEMAS = Path(__file__).resolve().parents[2] / "protocols" / "schemas" / "console"


@cache
def console_schemas() -> Mapping[str, Mapping[str, dict[str, Any]]]:
    """``{"events": {kind: schema}, "requests": {kind: schema}}``, each named for its kind."""
    schemas = load_schemas(CONSOLE_SCHEMAS, ("events", "requests"))
    for direction in schemas.values():
        for kind, schema in direction.items():
            assert schema["properties"]["kind"] == {"const": kind}, f"{kind}.json: kind"
    return schemas


@cache
def registry() -> Registry:
    """Every console and headset schema by its ``$id``."""
    common = json.loads((CONSOLE_SCHEMAS / "common.json").read_text(encoding="utf-8"))
    documents = [common]
    documents += [s for direction in console_schemas().values() for s in direction.values()]
    documents += [s for direction in load_schemas().values() for s in direction.values()]
    resources = [Resource.from_contents(document) for document in documents]
    return Registry().with_resources((str(r.contents["$id"]), r) for r in resources)


@cache
def _validator(direction: str, kind: str) -> jsonschema.protocols.Validator:
    return jsonschema.Draft202012Validator(console_schemas()[direction][kind], registry=registry())


def problems(frame: Mapping[str, Any], direction: str = "events") -> list[str]:
    """What is wrong with ``frame`` (empty: it matches the schema of its kind)."""
    kind = frame.get("kind")
    if kind not in console_schemas()[direction]:
        known = sorted(console_schemas()[direction])
        return [f"kind {kind!r} has no schema in protocols/schemas/console/{direction} {known}"]
    errors = _validator(direction, str(kind)).iter_errors(dict(frame))
    return [
        f"{kind}: {'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message}" for e in errors
    ]


def check_event(frame: Mapping[str, Any]) -> None:
    """Raise ``AssertionError`` naming what breaks the wire format in a server -> console frame."""
    found = problems(frame, "events")
    assert not found, "\n".join(found)


def check_request(frame: Mapping[str, Any]) -> None:
    """Raise ``AssertionError`` naming what breaks the wire format in a console -> server frame."""
    found = problems(frame, "requests")
    assert not found, "\n".join(found)
