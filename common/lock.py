"""One writer per run folder: an exclusive OS lock held for a command's whole run.

The lock is ``flock`` on ``<folder>/.lock``. The OS drops it when its holder's last descriptor closes, so a
process killed by SIGKILL leaves no stale lock; the file itself stays, holding the last holder's pid and
command for the message a second writer prints. Rollout workers are spawned (a new interpreter), so they
do not inherit the descriptor and cannot keep the lock alive after their parent dies.
"""

import fcntl
import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from common.errors import UserError

LOCK_FILE = ".lock"
_HOLDER_WAIT_S = 1.0  # a holder writes its name right after taking the lock


def _holder(fd: int) -> str:
    """``pid N (`command`)`` of the process holding the lock, as it wrote itself into the file."""
    deadline = time.monotonic() + _HOLDER_WAIT_S
    while True:
        text = os.pread(fd, 4096, 0).decode("utf-8", errors="replace")
        try:
            record = json.loads(text)
            return f"pid {record['pid']} (`{record['command']}`)"
        except (json.JSONDecodeError, KeyError, TypeError):
            if time.monotonic() > deadline:
                return "another process"
            time.sleep(0.05)


@contextmanager
def folder_lock(folder: Path, command: str, shared: bool = False) -> Iterator[None]:
    """Hold the exclusive lock of ``folder`` (made if missing) while the block runs; a second writer
    gets a :class:`UserError` naming the holder at once, having written nothing.

    ``shared`` takes the lock together with other shared holders, for cooperating writers that touch
    disjoint files (the per-method tasks of one sweep seed); it still excludes every exclusive holder.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    except (FileExistsError, NotADirectoryError):
        raise UserError(
            f"{folder} or a folder above it is not a directory; choose another --run-dir"
        ) from None
    except PermissionError:
        raise UserError(f"cannot lock {folder}: permission denied; choose a writable --run-dir") from None
    try:
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(
                f"{folder} is in use by {_holder(fd)}; wait for it to finish or choose another --run-dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "command": command}).encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock
