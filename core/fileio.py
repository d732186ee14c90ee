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
    """Write ``data`` to ``path`` through a temporary file beside it, renamed over it: the old
    file or the new one, never half of one. An OSError names ``path``, not the temporary file."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_orphans(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~UMASK)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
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


def load_npz_mapped(path: str | os.PathLike) -> dict:
    """The arrays of an ``.npz`` file, memory-mapped where stored uncompressed (``np.savez``): the
    operating system reads each part when it is first used, so opening a large file costs nothing.

    Raises ValueError (or zipfile.BadZipFile, OSError) for a file that is not such an archive.
    """
    import struct
    import zipfile

    import numpy as np
    fmt = np.lib.format
    out = {}
    with zipfile.ZipFile(path) as archive, open(path, "rb") as fh:
        for info in archive.infolist():
            name = info.filename.removesuffix(".npy")
            if info.compress_type != zipfile.ZIP_STORED:
                with archive.open(info) as member:
                    out[name] = fmt.read_array(member, allow_pickle=False)
                continue
            fh.seek(info.header_offset)
            local = fh.read(30)
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                raise ValueError(f"member {info.filename}: no local header")
            name_length, extra_length = struct.unpack("<HH", local[26:30])
            fh.seek(info.header_offset + 30 + name_length + extra_length)
            version = fmt.read_magic(fh)
            if version not in ((1, 0), (2, 0)):
                raise ValueError(f"member {info.filename}: npy format {version} is not supported")
            read_header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, fortran, dtype = read_header(fh)
            if dtype.hasobject:
                raise ValueError(f"member {info.filename}: holds Python objects")
            size = int(np.prod(shape)) * dtype.itemsize
            if fh.tell() + size > info.header_offset + 30 + name_length + extra_length + info.file_size:
                raise ValueError(f"member {info.filename}: shorter than its header says")
            out[name] = np.empty(shape, dtype) if size == 0 else \
                np.memmap(path, dtype=dtype, mode="r", offset=fh.tell(), shape=shape, order="F" if fortran else "C")
    return out


def not_a_file(path: str | os.PathLike) -> str | None:
    """Why ``path`` is not a regular file one can read ("no such file", "a folder, not a file",
    "a named pipe (FIFO), not a file", ...), or None when it is one."""
    import stat
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return "a link to a file that is not there" if p.is_symlink() else "no such file"
    except OSError as exc:
        return exc.strerror or str(exc)
    if stat.S_ISREG(mode):
        return None
    for test, what in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device")):
        if test(mode):
            return f"{what}, not a file"
    return "not a regular file"
