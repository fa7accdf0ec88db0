"""The schema checks of the headset protocol: the schema files, loaded, checked and compiled.

:func:`load_schemas` reads ``protocols/schemas/`` (draft 2020-12, checked);
:func:`fast_check` compiles a schema into a quick yes/no check
(``fastjsonschema``), refusing keywords the two drafts do not read alike, so
``jsonschema`` runs only on a "no", to name the violation; :func:`checkers`
gives each headset message type its validator with the long arrays
(:data:`BULK_ARRAYS`) split off and checked vectorised.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Final

import fastjsonschema
import jsonschema

from study.sansio.messages import MESSAGES
from study.shipped import SCHEMAS

SCHEMAS_DIR: Final = SCHEMAS

BULK_ARRAYS: Final[Mapping[str, tuple[str, ...]]] = {"state": ("distances", "hit_ids")}
"""Per message type, the long arrays whose items are checked vectorised."""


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


class UnsupportedSchemaError(ValueError):
    """A schema keyword the codec's fast check would not read as ``jsonschema`` does.

    A developer's error in ``protocols/schemas/``, not a user's.
    """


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
class Checker:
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


def checkers() -> dict[str, Checker]:
    checkers = {}
    for message_type, schema in load_schemas()["headset"].items():
        reduced = copy.deepcopy(schema)
        bulk = {}
        for name in BULK_ARRAYS.get(message_type, ()):
            bulk[name] = _item_checker(name, reduced["properties"][name].pop("items"))
        checkers[message_type] = Checker(
            jsonschema.Draft202012Validator(reduced), fast_check(reduced), bulk
        )
    assert set(checkers) == set(MESSAGES), "every schema file needs a builder and back"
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
