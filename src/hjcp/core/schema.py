"""The workflow config's schema, the one place that bounds every key, and the error a bad key raises.

``DDPGConfig`` checks itself against the schema's ``train`` section here, so
the learner and the workflow agree on every bound without the learner
knowing the workflow.
"""

from __future__ import annotations

import functools
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config file or key that cannot be used; the message names it."""


SCHEMA = Path(__file__).parents[1] / "schemas" / "config.schema.yaml"


@functools.cache
def _schema() -> dict:
    return yaml.safe_load(SCHEMA.read_text())


def check_section(section: str, values: dict) -> None:
    """Check one config section's ``values`` against its part of the schema, with integers that must be ints.

    This is how ``DDPGConfig`` checks itself, so the schema is the one place
    that bounds every training key. A failure names ``section.key``.
    """
    from jsonschema import Draft202012Validator, validators

    strict_int = Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda _, value: isinstance(value, int) and not isinstance(value, bool))
    validator = validators.extend(Draft202012Validator, type_checker=strict_int)(_schema()["properties"][section])
    errors = sorted(validator.iter_errors(values), key=lambda e: [str(part) for part in e.absolute_path])
    if errors:
        error = errors[0]
        where = ".".join([section, *(str(part) for part in error.absolute_path)])
        if error.validator == "additionalProperties":
            where = section
        raise ConfigError(f"{where}: {error.message} (schema rule {error.validator!r})")


def _resolve(schema: dict) -> dict:
    """A subschema, with the one form of ``$ref`` the schema uses (``#/properties/<section>``) followed."""
    ref = schema.get("$ref")
    if not ref:
        return schema
    node = _schema()
    for part in ref.removeprefix("#/").split("/"):
        node = node[part]
    return node


def unknown_keys(config: dict) -> list[str]:
    """One short line per key that the schema does not know: where it is, and the three nearest keys it does, or,
    for a key that moved (a section's ``x-moved``), where it lives now.

    Checked before the schema's own validation, whose message for an unknown key quotes the whole section.
    """
    import difflib

    found = []

    def walk(values, schema: dict, where: str) -> None:
        schema = _resolve(schema)
        if not isinstance(values, dict) or "properties" not in schema and "additionalProperties" not in schema:
            return
        known = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, value in values.items():
            path = f"{where}.{key}" if where else str(key)
            if key in known:
                walk(value, known[key], path)
            elif isinstance(extra, dict):
                walk(value, extra, path)
            elif key in schema.get("x-moved", {}):
                found.append(f"{path}: now {where}.{schema['x-moved'][key]}")
            elif extra is False:
                near = difflib.get_close_matches(str(key), list(known), n=3, cutoff=0.0)
                found.append(f"{path}: no such key in {where or 'the config'}; the nearest are "
                             + ", ".join(near))

    walk(config, _schema(), "")
    return found


def schema_keys(section: str) -> set[str]:
    """The keys a config section may hold."""
    return set(_schema()["properties"][section]["properties"])
