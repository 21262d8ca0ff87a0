"""Atomic artifact writes, checked reads and content digests of files."""

import errno
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError

_UMASK = os.umask(0)
os.umask(_UMASK)


def _ensure_dir(path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise UserError(f"{path} or a folder above it is not a directory; choose another --run-dir") from None
    except PermissionError:
        raise UserError(f"cannot create {path}: permission denied; choose a writable --run-dir") from None


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one rename."""
    _ensure_dir(path.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp's 0600 would make artifacts private to their writer
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_error(path: Path, exc: OSError) -> UserError:
    advice = "free some space" if exc.errno == errno.ENOSPC else "choose another --run-dir"
    return UserError(f"cannot write {path}: {exc.strerror}; {advice}")


def write_text(path: Path, text: str) -> None:
    try:
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise _write_error(path, exc) from exc


def to_json(data: Any) -> str:
    """The JSON text artifacts are stored as (numpy arrays and scalars allowed)."""
    return json.dumps(data, indent=2, sort_keys=False, default=_jsonable) + "\n"


def write_json(path: Path, data: Any) -> None:
    write_text(path, to_json(data))


def write_if_changed(path: Path, text: str) -> bool:
    """Write ``text`` only if it differs, so the file's mtime records the last real change."""
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return False
    write_text(path, text)
    return True


def copy_file(source: Path, target: Path) -> None:
    """Copy ``source`` onto ``target`` atomically."""
    try:
        with atomic_path(target) as tmp:
            shutil.copyfile(source, tmp)
    except OSError as exc:
        raise _write_error(target, exc) from exc


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as handle:
            np.savez_compressed(handle, **arrays)  # type: ignore[arg-type]
    except OSError as exc:
        raise _write_error(path, exc) from exc


def read_json(path: Path, what: str, stage: str) -> Any:
    """Read a JSON artifact; a missing or corrupt file names the stage that makes it."""
    if not path.is_file():
        raise UserError(f"{what} {path} does not exist; run `irl {stage}` first")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{what} {path} is not valid JSON ({exc}); rerun `irl {stage} --force`") from None


def make_staging_dir(final: Path) -> Path:
    """A fresh temporary folder beside ``final``, to be renamed onto it when complete."""
    _ensure_dir(final.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    return tmp


def publish_folder(staging: Path, final: Path, keep_existing: bool = False) -> None:
    """Rename a complete staging folder onto ``final`` in one step, so a folder that exists is whole.

    An existing ``final`` is replaced, or with ``keep_existing`` kept (content-keyed work that another
    writer finished first: the same bytes) and the staging folder dropped.
    """
    if keep_existing:
        try:
            os.replace(staging, final)
        except OSError:  # a non-empty ``final``: published by a writer that finished first
            if not final.is_dir():
                raise
            shutil.rmtree(staging, ignore_errors=True)
        return
    if final.exists():
        shutil.rmtree(final)
    os.replace(staging, final)


@contextmanager
def staged_folder(final: Path, keep_existing: bool = False) -> Iterator[Path]:
    """Yield a fresh staging folder beside ``final``; when the block succeeds it is published onto
    ``final`` (see :func:`publish_folder`), when it fails it is removed."""
    staging = make_staging_dir(final)
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    publish_folder(staging, final, keep_existing)


def content_key(record: Any) -> str:
    """SHA-256 of a JSON-able record (keys sorted): the name of work that depends on exactly it."""
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def finished_with_key(folder: Path, key: str, what: str, stage: str) -> Any | None:
    """``folder/metrics.json`` where the work in ``folder`` was finished from exactly ``key`` (the
    content key it recorded there), else None: finished work is reused only when all it depends on is
    equal. A damaged file is a one-line error naming ``stage``."""
    metrics = folder / "metrics.json"
    if not metrics.is_file():
        return None
    done = read_json(metrics, what, stage)
    return done if isinstance(done, dict) and done.get("key") == key else None


def remove_leftovers(directory: Path) -> None:
    """Delete temporary files and folders a killed process left behind."""
    for leftover in directory.glob(".*.tmp"):
        if leftover.is_dir():
            shutil.rmtree(leftover, ignore_errors=True)
        else:
            leftover.unlink(missing_ok=True)


def file_digest(path: Path) -> str | None:
    """SHA-256 of a file's content, or None when it does not exist: freshness that no mtime can fake."""
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot store {type(value).__name__} in JSON")
