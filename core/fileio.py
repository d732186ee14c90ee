"""Atomic file writes: a crash mid-save never leaves a half-written file under the real name.

The data goes to a temporary file beside the target, is synced, renamed over
the target, and the folder is synced too, so the save survives a power loss,
not only a killed process. The file gets the permissions the user's umask
gives new files. Temporary files that an interrupted save left behind are
removed by the next save of the same file.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# read once: setting the umask to read it is not safe while worker threads create files
UMASK = _read_umask()


def remove_orphans(path: Path) -> None:
    """Delete temporary files of earlier, interrupted saves of ``path``."""
    for orphan in path.parent.glob(f".{path.name}.*.tmp"):
        orphan.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~UMASK)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:
        folder = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return  # a folder that cannot be opened cannot be synced; the rename is done
    try:
        os.fsync(folder)
    except OSError:
        pass  # some file systems refuse to sync a folder
    finally:
        os.close(folder)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
