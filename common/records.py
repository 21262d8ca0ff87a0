"""JSON artifacts read and written through frozen dataclasses, so a renamed field is a type error at
the reader, not a ``KeyError`` three modules away.

A record class is a frozen dataclass with a ``SCHEMA`` version (stored as ``schema_version``); a field
may name its JSON key with ``field(metadata={"json": "lambda"})``; nested records, tuples of records and
dicts of records are converted both ways. A class with ``OMIT_DEFAULTS = True`` leaves out of its JSON
every field that holds its default (a record of many optional parts writes only those it has).
Reading checks that every field without a default is present and that the schema version is the one
this code writes.
"""

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar, Union

from common.errors import UserError
from common.files import read_json, write_json

R = TypeVar("R")


def _key(field: dataclasses.Field) -> str:
    return field.metadata.get("json", field.name)


def to_json_data(record: Any) -> Any:
    """A record (or a value inside one) as JSON-able data, with ``schema_version`` first."""
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        data: dict[str, Any] = {}
        if hasattr(record, "SCHEMA"):
            data["schema_version"] = record.SCHEMA
        omit = getattr(record, "OMIT_DEFAULTS", False)
        for field in dataclasses.fields(record):
            value = getattr(record, field.name)
            if not (omit and _is_default(field, value)):
                data[_key(field)] = to_json_data(value)
        return data
    if isinstance(record, tuple | list):
        return [to_json_data(item) for item in record]
    if isinstance(record, dict):
        return {key: to_json_data(value) for key, value in record.items()}
    return record


def _is_default(field: dataclasses.Field, value: Any) -> bool:
    if field.default is not dataclasses.MISSING:
        return bool(value == field.default)
    if field.default_factory is not dataclasses.MISSING:
        return bool(value == field.default_factory())
    return False


def _convert(annotation: Any, value: Any, where: str) -> Any:
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (Union, types.UnionType):
        record_types = [a for a in args if dataclasses.is_dataclass(a)]
        if value is None or not record_types:
            return value
        annotation, origin, args = record_types[0], None, ()
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return from_json_data(annotation, value, where)
    if origin is tuple:
        if not isinstance(value, list):
            raise TypeError(f"{where} is not a list")
        return tuple(_convert(args[0], item, where) for item in value)
    if origin is dict and args and _holds_records(args[1]):
        if not isinstance(value, dict):
            raise TypeError(f"{where} is not a JSON object")
        return {key: _convert(args[1], item, f"{where}: {key}") for key, item in value.items()}
    return value


def _holds_records(annotation: Any) -> bool:
    """Whether values of ``annotation`` are records, or dicts of them, to convert."""
    if dataclasses.is_dataclass(annotation):
        return True
    return typing.get_origin(annotation) is dict and _holds_records(typing.get_args(annotation)[1])


def from_json_data(cls: type[R], data: Any, where: str) -> R:
    """``data`` as a ``cls``; a missing field or another schema version raises ``TypeError``/``KeyError``."""
    if not isinstance(data, dict):
        raise TypeError(f"{where} is not a JSON object")
    schema = getattr(cls, "SCHEMA", None)
    if schema is not None and data.get("schema_version") != schema:
        raise KeyError(f"schema_version {schema} (found {data.get('schema_version')!r})")
    hints = typing.get_type_hints(cls)
    values = {}
    for field in dataclasses.fields(cls):  # type: ignore[arg-type]
        key = _key(field)
        if key in data:
            values[field.name] = _convert(hints[field.name], data[key], f"{where}: {key}")
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise KeyError(key)
    return cls(**values)


def write_record(path: Path, record: Any) -> None:
    write_json(path, to_json_data(record))


def read_record_file(cls: type[R], path: Path, what: str, stage: str) -> R:
    """Read a record artifact; a missing, corrupt, incomplete or older file names the stage to rerun."""
    data = read_json(path, what, stage)
    try:
        return from_json_data(cls, data, str(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{what} {path} lacks {exc} or is malformed; rerun `irl {stage} --force`") from None
