"""Reading a recipe file strictly: YAML, its numbers, and the recipe's JSON Schema.

PyYAML alone takes a key given twice silently (the last wins) and reads
``.nan`` and ``1e999`` as numbers; :func:`load_yaml` refuses both, naming
the key and its lines or the field. :func:`check_schema` checks the parsed
data against ``schemas/recipe.schema.json`` and turns the first failure into
one message that names the field (``flights[0].altitude``) and what was
expected.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import jsonschema
import yaml

from dtdata.errors import RecipeError
from dtdata.resources import load_json_schema

__all__ = ["load_yaml", "check_finite", "check_schema", "field_path"]


class _RecipeLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but dates stay text (``2026-13-45`` is then a recipe error, not a crash).

    ``location.date`` is checked as a calendar date by ``dtdata.recipe._check_date``;
    an unquoted ``2026-05-14`` is the same as a quoted one.
    """


_RecipeLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:timestamp"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}


def load_yaml(text: str, source: str) -> Any:
    """Parse a recipe's YAML, refusing a key given twice in one mapping (PyYAML keeps the last silently)."""
    loader = _RecipeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_duplicate_keys(node, [], source)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _check_duplicate_keys(node: yaml.Node, path: list[Any], source: str, above: tuple[int, ...] = ()) -> None:
    """Refuse a key given twice in one mapping, and an alias that contains itself."""
    if id(node) in above:
        raise RecipeError(f"{source}: {field_path(path)}: a YAML alias that contains itself; expected plain data")
    above = (*above, id(node))
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                line = key.start_mark.line + 1
                if key.value in seen:
                    where = "at the top level" if not path else f"in {field_path(path)}"
                    raise RecipeError(
                        f"{source}: key {key.value!r} given twice {where} (lines {seen[key.value]} and {line}); "
                        "expected each key once (YAML would keep only the last)"
                    )
                seen[key.value] = line
            name = key.value if isinstance(key, yaml.ScalarNode) else "?"
            _check_duplicate_keys(value, [*path, name], source, above)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_duplicate_keys(item, [*path, i], source, above)


def check_finite(value: Any, path: list[Any], source: str) -> None:
    """Refuse NaN and infinity anywhere in the recipe (``.nan``, ``.inf``, ``1e999``): no field takes them."""
    if isinstance(value, float) and not math.isfinite(value):
        raise RecipeError(f"{source}: {field_path(path)}: expected a finite number, got {value!r}")
    if isinstance(value, Mapping):
        for k, v in value.items():
            check_finite(v, [*path, k], source)
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            check_finite(v, [*path, i], source)


def _validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(load_json_schema("recipe"))


def check_schema(data: Any, source: str) -> None:
    if not isinstance(data, Mapping):
        raise RecipeError(
            f"{source}: expected a mapping with 'dataset' and 'flights' at the top level, "
            f"got {_describe(data)}"
        )
    check_finite(data, [], source)
    errors = sorted(_validator().iter_errors(data), key=_error_rank)
    if errors:
        first = errors[0]
        more = f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
        raise RecipeError(f"{source}: {_format_error(first)}{more if len(errors) > 1 else ''}")


def _error_rank(err: jsonschema.ValidationError) -> tuple[Any, ...]:
    # Report errors in document order, deepest first within a path.
    return (tuple(str(p) for p in err.absolute_path), -len(err.absolute_path))


def field_path(parts: Iterable[Any]) -> str:
    """Format a JSON path as ``flights[1].gcps[2].world``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out or "<top level>"


def _format_error(err: jsonschema.ValidationError) -> str:
    path = list(err.absolute_path)
    where = field_path(path)
    v = err.validator
    schema = err.schema if isinstance(err.schema, Mapping) else {}
    if v == "additionalProperties":
        allowed = sorted(schema.get("properties", {}))
        extra = sorted(set(err.instance) - set(allowed)) if isinstance(err.instance, Mapping) else []
        key = extra[0] if extra else "?"
        return (
            f"{field_path([*path, key])}: unknown key '{key}'; expected one of: "
            + ", ".join(allowed)
        )
    if v == "required":
        missing = err.message.split("'")[1] if "'" in err.message else err.message
        return f"{field_path([*path, missing])}: required field is missing"
    if v == "type":
        expected = schema.get("type")
        if isinstance(expected, list):
            expected = " or ".join(expected)
        return f"{where}: expected {expected}, got {_describe(err.instance)}"
    if v == "enum":
        choices = ", ".join(repr(c) for c in schema.get("enum", []))
        return f"{where}: expected one of {choices}, got {_describe(err.instance)}"
    if v in ("minItems", "maxItems") and schema.get("minItems") == schema.get("maxItems") == 2:
        return f"{where}: expected a pair [a, b] of 2 numbers, got {_describe(err.instance)}"
    if v in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        words = {
            "minimum": ">=",
            "maximum": "<=",
            "exclusiveMinimum": ">",
            "exclusiveMaximum": "<",
        }
        return f"{where}: expected a value {words[v]} {err.validator_value}, got {err.instance!r}"
    if v == "minItems":
        return f"{where}: expected at least {err.validator_value} items, got {len(err.instance)}"
    if v == "pattern":
        return f"{where}: {err.instance!r} does not have the expected form ({err.validator_value})"
    if v == "minLength":
        return f"{where}: expected a non-empty string"
    if v in ("oneOf", "anyOf"):
        alternatives = " or ".join(_expected(sub) for sub in err.validator_value)
        return f"{where}: expected {alternatives}, got {_describe(err.instance)}"
    return f"{where}: {err.message}"


def _expected(schema: Mapping[str, Any]) -> str:
    """What one alternative of a ``oneOf``/``anyOf`` accepts, in words: ``'auto'``, ``a number > 0 and <= 1``."""
    if "const" in schema:
        return repr(schema["const"])
    if "enum" in schema:
        return "one of " + ", ".join(repr(c) for c in schema["enum"])
    bounds = [
        f"{word} {schema[key]}"
        for key, word in (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<"))
        if key in schema
    ]
    return f"a {schema.get('type', 'value')}" + (" " + " and ".join(bounds) if bounds else "")


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value!r}"
    if isinstance(value, int | float):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__
