"""Checking a parsed TOML document section by section: known sections and keys, types, allowed values."""

import dataclasses
import typing
from typing import Any

from common.errors import UserError
from irl.config.checks import check_across_sections
from irl.config.sections import Config


def _type_ok(value: Any, annotation: Any) -> bool:
    if annotation is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    origin = typing.get_origin(annotation)
    if origin is list:
        (item,) = typing.get_args(annotation)
        return isinstance(value, list) and all(_type_ok(v, item) for v in value)
    return isinstance(value, annotation)


def _type_name(annotation: Any) -> str:
    return (
        getattr(annotation, "__name__", str(annotation))
        if typing.get_origin(annotation) is None
        else str(annotation)
    )


def _build_section(name: str, cls: type, raw: Any, source: str) -> Any:
    if not isinstance(raw, dict):
        raise UserError(f"{source}: [{name}] must be a table of keys, got {raw!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in raw.items():
        if key not in fields:
            raise UserError(
                f"{source}: unknown key {name}.{key}; allowed keys of [{name}]: {', '.join(fields)}"
            )
        meta = fields[key].metadata
        if not _type_ok(value, hints[key]):
            raise UserError(
                f"{source}: {name}.{key} = {value!r} has the wrong type; expected {meta['allowed']}"
            )
        if hints[key] is float:
            value = float(value)
        if not meta["check"](value):
            raise UserError(f"{source}: {name}.{key} = {value!r} is invalid; expected {meta['allowed']}")
        values[key] = value
    return cls(**values)


def config_from_dict(raw: dict[str, Any], source: str) -> Config:
    """Validate a parsed TOML document; every problem raises :class:`UserError` naming key and value."""
    sections = {f.name: f for f in dataclasses.fields(Config)}
    built = {}
    for name, value in raw.items():
        if name not in sections:
            raise UserError(f"{source}: unknown section [{name}]; allowed sections: {', '.join(sections)}")
        built[name] = _build_section(name, typing.get_type_hints(Config)[name], value, source)
    config = Config(**built)
    check_across_sections(config, source)
    return config
