"""The on-disk cache of analyses, keyed by file content."""
from __future__ import annotations

import hashlib
import io
import os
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
