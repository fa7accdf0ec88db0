"""A JSON Schema subset compiled to closures: a fast yes/no check in front of ``jsonschema``.

``jsonschema`` walks a schema anew for every instance and costs about 0.5 ms
for one headset ``state`` message even without its lidar arrays, more than
the whole policy step. :func:`compile_schema` turns a schema that uses only
the keywords below into one nested closure that answers "valid?" in tens of
microseconds. The codec asks it first and asks ``jsonschema`` only when the
answer is no, for the error message: ``jsonschema`` stays the authority on
what a violation is, and tests check that both agree on valid and mutated
messages.

Supported keywords (draft 2020-12 semantics): ``type``, ``const``, ``enum``,
``minimum``, ``maximum``, ``exclusiveMinimum``, ``exclusiveMaximum``,
``minLength``, ``maxLength``, ``pattern``, ``minItems``, ``maxItems``,
``items``, ``properties``, ``required``, ``additionalProperties``,
``propertyNames``, ``anyOf``; annotations (``$schema``, ``$id``, ``title``,
``description``) are ignored. Any other keyword raises
:class:`UnsupportedSchemaError`, so a schema change cannot silently weaken
the check.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from typing import Any

Check = Callable[[Any], bool]

ANNOTATIONS = frozenset({"$schema", "$id", "title", "description"})


class UnsupportedSchemaError(ValueError):
    """The schema uses a keyword this compiler does not implement (an internal limit)."""


def _is_number(x: Any) -> bool:
    return (type(x) is int) or (type(x) is float)


def _is_integer(x: Any) -> bool:
    # Draft 4 and later: a number with a zero fractional part is an integer.
    return type(x) is int or (type(x) is float and x.is_integer())


TYPES: Mapping[str, Check] = {
    "object": lambda x: type(x) is dict,
    "array": lambda x: type(x) is list,
    "string": lambda x: type(x) is str,
    "number": _is_number,
    "integer": _is_integer,
    "boolean": lambda x: type(x) is bool,
    "null": lambda x: x is None,
}


def _json_equal(a: Any, b: Any) -> bool:
    """Equality as JSON Schema means it: booleans are not numbers."""
    if type(a) is bool or type(b) is bool:
        return type(a) is type(b) and a == b
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_json_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_json_equal(a[k], b[k]) for k in a)
    return bool(a == b)


def compile_schema(schema: Mapping[str, Any] | bool) -> Check:
    """One closure that returns whether an instance is valid under ``schema``."""
    if schema is True:
        return lambda x: True
    if schema is False:
        return lambda x: False
    assert isinstance(schema, Mapping)
    checks: list[Check] = []
    for keyword, value in schema.items():
        if keyword in ANNOTATIONS or keyword in ("required", "additionalProperties"):
            continue
        builder = _KEYWORDS.get(keyword)
        if builder is None:
            raise UnsupportedSchemaError(f"keyword {keyword!r} is not supported")
        checks.append(builder(value, schema))
    if "properties" not in schema and ("required" in schema or "additionalProperties" in schema):
        checks.append(_object_rules({}, schema))
    if len(checks) == 1:
        return checks[0]
    return lambda x: all(check(x) for check in checks)


def _type(value: Any, schema: Mapping[str, Any]) -> Check:
    names = value if isinstance(value, list) else [value]
    tests = [TYPES[name] for name in names]
    if len(tests) == 1:
        return tests[0]
    return lambda x: any(test(x) for test in tests)


def _numeric(compare: Callable[[Any, Any], bool]) -> Callable[[Any, Mapping[str, Any]], Check]:
    def build(bound: Any, schema: Mapping[str, Any]) -> Check:
        return lambda x: not _is_number(x) or compare(x, bound)

    return build


def _length(compare: Callable[[int, int], bool], kind: type) -> Callable[[Any, Any], Check]:
    def build(bound: int, schema: Mapping[str, Any]) -> Check:
        return lambda x: type(x) is not kind or compare(len(x), bound)  # type: ignore[arg-type]

    return build


def _pattern(value: str, schema: Mapping[str, Any]) -> Check:
    search = re.compile(value).search
    return lambda x: type(x) is not str or search(x) is not None


def _items(value: Any, schema: Mapping[str, Any]) -> Check:
    item = compile_schema(value)
    return lambda x: type(x) is not list or all(item(v) for v in x)


def _property_names(value: Any, schema: Mapping[str, Any]) -> Check:
    name = compile_schema(value)
    return lambda x: type(x) is not dict or all(name(k) for k in x)


def _any_of(value: list[Any], schema: Mapping[str, Any]) -> Check:
    options = [compile_schema(option) for option in value]
    return lambda x: any(option(x) for option in options)


def _object_rules(properties: Mapping[str, Any], schema: Mapping[str, Any]) -> Check:
    """``properties``, ``required`` and ``additionalProperties`` together, in one pass."""
    compiled = {name: compile_schema(sub) for name, sub in properties.items()}
    required = tuple(schema.get("required", ()))
    additional = schema.get("additionalProperties", True)
    extra = compile_schema(additional) if additional is not True else None

    def check(x: Any) -> bool:
        if type(x) is not dict:
            return True
        for name in required:
            if name not in x:
                return False
        for name, v in x.items():
            sub = compiled.get(name)
            if sub is not None:
                if not sub(v):
                    return False
            elif extra is not None and not extra(v):
                return False
        return True

    return check


_KEYWORDS: Mapping[str, Callable[[Any, Mapping[str, Any]], Check]] = {
    "type": _type,
    "const": lambda value, schema: lambda x: _json_equal(x, value),
    "enum": lambda value, schema: lambda x: any(_json_equal(x, v) for v in value),
    "minimum": _numeric(lambda x, b: x >= b),
    "maximum": _numeric(lambda x, b: x <= b),
    "exclusiveMinimum": _numeric(lambda x, b: x > b),
    "exclusiveMaximum": _numeric(lambda x, b: x < b),
    "minLength": _length(lambda n, b: n >= b, str),
    "maxLength": _length(lambda n, b: n <= b, str),
    "minItems": _length(lambda n, b: n >= b, list),
    "maxItems": _length(lambda n, b: n <= b, list),
    "pattern": _pattern,
    "items": _items,
    "propertyNames": _property_names,
    "anyOf": _any_of,
    "properties": _object_rules,
}
