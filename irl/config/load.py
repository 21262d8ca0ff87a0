"""Loading a config file with overrides, and writing a stage's sections back as its parameter file."""

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any

import tomli_w

from common.errors import UserError
from irl.config.sections import Config
from irl.config.validate import config_from_dict


def load_config(path: Path, overrides: list[str] = ()) -> Config:  # type: ignore[assignment]
    """Read, override (``section.key=value``, the value in TOML syntax or a bare word) and validate."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"config file {path} does not exist; pass an existing --config file") from None
    except IsADirectoryError:
        raise UserError(f"config path {path} is a directory; pass a TOML file to --config") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"config file {path} is not valid TOML: {exc}") from None
    for override in overrides:
        apply_override(raw, override)
    return config_from_dict(raw, str(path))


def apply_override(raw: dict[str, Any], override: str) -> None:
    """Set ``section.key=value`` in a parsed document, parsing value as TOML (or a bare string)."""
    target, sep, text = override.partition("=")
    section, dot, key = target.strip().partition(".")
    if not sep or not dot or not section or not key:
        raise UserError(f"override {override!r} must look like section.key=value, e.g. expert.algo=ddpg")
    raw.setdefault(section, {})[key.strip()] = parse_value(text)


def parse_value(text: str) -> Any:
    """An override's value as TOML reads it (a number stays a number), or the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def section_toml(config: Config, *names: str) -> str:
    """The TOML text of the named sections (or single keys, ``section.key``): a stage's parameter file."""
    full = config.to_dict()
    chosen: dict[str, dict[str, Any]] = {}
    for name in names:
        section, _, key = name.partition(".")
        values = full[section] if not key else {key: full[section][key]}
        chosen.setdefault(section, {}).update(values)
    return tomli_w.dumps(chosen)


def describe_keys() -> str:
    """Every section and key with its default, allowed values and meaning (for the README and --help)."""
    lines = []
    for section in dataclasses.fields(Config):
        cls = typing.get_type_hints(Config)[section.name]
        lines.append(cls.__doc__.splitlines()[0])
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc,operator]
            value = tomli_w.dumps({"v": default})[4:].strip()
            lines.append(f"  {f.name} = {value}: {f.metadata['doc']} ({f.metadata['allowed']})")
    return "\n".join(lines)
