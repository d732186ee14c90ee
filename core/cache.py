"""The on-disk cache of analyses, keyed by file content."""
from __future__ import annotations

import hashlib
import io
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .fileio import atomic_write_bytes


def cache_dir() -> Path:
    """``$CHOREO_CACHE``, else ``$XDG_CACHE_HOME/choreo-studio``, else ``~/.cache/choreo-studio``."""
    if os.environ.get("CHOREO_CACHE"):
        return Path(os.environ["CHOREO_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "choreo-studio"


def content_key(*parts: str | os.PathLike | bytes) -> str:
    """SHA-256 over file contents (for paths) and literal bytes, in order."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, bytes):
            h.update(part)
        else:
            with open(part, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
        h.update(b"\0")
    return h.hexdigest()


FRESH_SECONDS = 2.0  # a file changed this recently may change again within one tick of its clock


def remembered_key(*parts: str | os.PathLike | bytes) -> str:
    """``content_key(*parts)``, remembered in the cache under each file's size, modification and
    change times and inode: while none of them changes, the files are not read again (hashing a
    910-dance library's 400 MB took 0.4 s of every opening). A file changed within FRESH_SECONDS
    is not remembered (file times tick coarsely, so a change within the same tick would keep them),
    and the change time, which no program sets, moves with any rewrite or restored time."""
    signature = hashlib.sha256()
    newest = 0
    for part in parts:
        if isinstance(part, bytes):
            signature.update(b"b%d:" % len(part) + part)
        else:
            st = os.stat(part)
            newest = max(newest, st.st_mtime_ns, st.st_ctime_ns)
            signature.update(f"f{os.fspath(part)}\0{st.st_size}\0{st.st_mtime_ns}\0{st.st_ctime_ns}\0"
                             f"{st.st_ino}\0{st.st_dev}\0".encode())
    memo = cache_dir() / "keys" / signature.hexdigest()
    try:
        key = memo.read_text(encoding="ascii")
        if len(key) == 64 and all(c in "0123456789abcdef" for c in key):
            return key
    except (OSError, UnicodeDecodeError):
        pass
    key = content_key(*parts)
    if time.time_ns() - newest > FRESH_SECONDS * 1e9:
        try:
            atomic_write_bytes(memo, key.encode())
        except OSError:
            pass  # a read-only cache only costs speed
    return key


def load_arrays(kind: str, key: str) -> dict[str, np.ndarray] | None:
    path = cache_dir() / kind / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError):
        return None


def save_arrays(kind: str, key: str, arrays: dict[str, np.ndarray], compress: bool = True) -> None:
    """Store arrays under (kind, key); ``compress=False`` for large ones read on every run
    (inflating them would cost more than reading them; ``load_arrays`` reads either)."""
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    try:
        atomic_write_bytes(cache_dir() / kind / f"{key}.npz", buf.getvalue())
    except OSError:
        pass  # a read-only cache only costs speed


def load_raw_arrays(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """The arrays ``save_raw_arrays`` stored under (kind, key), or None if absent or unreadable."""
    folder = cache_dir() / kind / key
    try:
        return {p.stem: np.load(p, allow_pickle=False) for p in sorted(folder.glob("*.npy"))} or None
    except (OSError, ValueError, EOFError):
        return None


def save_raw_arrays(kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
    """Store arrays as .npy files of one folder: read straight into memory, with no archive, checksum
    or inflating (for large arrays read on every run, in the dtype they are used in). The folder
    appears whole (written under another name and renamed), and replaces a damaged one.

    Not memory-mapped: the layer steps read these arrays whole, and a map's first reads, a page
    fault per 4 KB, took longer than reading the files (opening 19,000 segments)."""
    folder = cache_dir() / kind / key
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        for orphan in folder.parent.glob(f".{key}.*.tmp"):  # of an earlier, interrupted save
            shutil.rmtree(orphan, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{key}.", suffix=".tmp"))
        try:
            for name, a in arrays.items():
                np.save(tmp / f"{name}.npy", np.ascontiguousarray(a), allow_pickle=False)
            shutil.rmtree(folder, ignore_errors=True)
            os.rename(tmp, folder)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError:
        pass  # a read-only cache only costs speed
