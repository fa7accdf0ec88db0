"""protocols/headset-protocol.md and the JSON Schemas cannot drift: every example validates."""

from __future__ import annotations

import json
import re

import jsonschema
import pytest

from study.sansio.codec import SCHEMAS_DIR, load_schemas

DOC = SCHEMAS_DIR.parent / "headset-protocol.md"


def examples() -> list[dict[str, object]]:
    """Every JSON object in the document's json code blocks (several may follow each other)."""
    decoder = json.JSONDecoder()
    found = []
    for block in re.findall(r"```json\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S):
        position = 0
        while block[position:].strip():
            position += len(block[position:]) - len(block[position:].lstrip())
            message, position = decoder.raw_decode(block, position)
            found.append(message)
    return found


def _with_placeholders_expanded(message: dict[str, object]) -> dict[str, object]:
    """The document abbreviates long arrays with a "... n numbers ..." string: fill them in."""
    full = dict(message)
    if full.get("type") == "state":
        full["distances"] = [6.0] * 360
        full["hit_ids"] = [None] * 360
    if full.get("type") == "step":
        full["g_star"] = [0.0] * 15
    return full


def test_the_document_has_an_example_of_every_message() -> None:
    schemas = load_schemas()
    shown = {str(m["type"]) for m in examples()}
    assert shown == set(schemas["headset"]) | set(schemas["server"])


@pytest.mark.parametrize("message", examples(), ids=lambda m: str(m["type"]))
def test_every_example_matches_its_schema(message: dict[str, object]) -> None:
    schemas = load_schemas()
    schema = schemas["headset"].get(str(message["type"])) or schemas["server"][str(message["type"])]
    jsonschema.validate(_with_placeholders_expanded(message), schema)


def test_the_document_the_server_and_both_headset_apps_speak_one_version() -> None:
    """The version is written in four places on purpose (each client states what it speaks,
    as an app built elsewhere would); a bump that misses one of them fails here."""
    from study.client import STATIC_DIR
    from study.sansio.codec import PROTOCOL_VERSION
    from study.sim import headset

    documented = re.match(r"# Headset protocol, version (\S+)\n", DOC.read_text(encoding="utf-8"))
    link_js = (STATIC_DIR / "js" / "link.js").read_text(encoding="utf-8")
    web_app = re.search(r"export const PROTOCOL_VERSION = '([^']+)';", link_js)
    assert documented is not None and web_app is not None
    versions = {
        "headset-protocol.md": documented.group(1),
        "study.sansio.codec": PROTOCOL_VERSION,
        "study.sim.headset": headset.PROTOCOL_VERSION,
        "study/client/static/js/link.js": web_app.group(1),
    }
    assert len(set(versions.values())) == 1, versions
