"""Memory-mapped reading of .npz archives."""
import zipfile

import numpy as np
import pytest

from core.fileio import load_npz_mapped


def test_stored_members_are_mapped_and_compressed_ones_read(tmp_path):
    a, b = np.arange(12, dtype=np.float32).reshape(3, 4), np.zeros((0, 3))
    np.savez(tmp_path / "plain.npz", a=a, b=b, c=np.asfortranarray(a))
    np.savez_compressed(tmp_path / "packed.npz", a=a)
    plain, packed = load_npz_mapped(tmp_path / "plain.npz"), load_npz_mapped(tmp_path / "packed.npz")
    assert isinstance(plain["a"], np.memmap) and np.array_equal(plain["a"], a)
    assert np.array_equal(plain["c"], a) and plain["b"].shape == (0, 3)
    assert not isinstance(packed["a"], np.memmap) and np.array_equal(packed["a"], a)


def test_a_truncated_archive_is_refused(tmp_path):
    np.savez(tmp_path / "a.npz", a=np.arange(1000.0))
    data = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[:len(data) // 2])
    with pytest.raises((ValueError, zipfile.BadZipFile)):
        load_npz_mapped(tmp_path / "cut.npz")


def test_not_a_file_says_what_a_path_is_instead(tmp_path):
    import os
    from core.fileio import not_a_file
    (tmp_path / "song.wav").write_bytes(b"x")
    os.mkfifo(tmp_path / "pipe.wav")
    (tmp_path / "link.wav").symlink_to(tmp_path / "gone.wav")
    assert not_a_file(tmp_path / "song.wav") is None
    assert not_a_file(tmp_path) == "a folder, not a file"
    assert not_a_file(tmp_path / "pipe.wav") == "a named pipe (FIFO), not a file"
    assert not_a_file(tmp_path / "link.wav") == "a link to a file that is not there"
    assert not_a_file(tmp_path / "none.wav") == "no such file"


def test_a_write_that_fails_names_the_file_asked_for_not_the_temporary_one(tmp_path, monkeypatch):
    import errno
    import os
    import pytest
    from core.fileio import atomic_write_bytes
    target = tmp_path / "dance.bvh"
    real_fdopen = os.fdopen

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fdopen", lambda fd, mode: Full(real_fdopen(fd, mode)))
    with pytest.raises(OSError) as caught:
        atomic_write_bytes(target, b"data")
    assert caught.value.filename == str(target) and caught.value.strerror == "No space left on device"
    assert list(tmp_path.iterdir()) == []  # no temporary file left, nothing written


def test_a_write_into_a_read_only_folder_names_the_file_asked_for(tmp_path):
    import os
    import pytest
    from core.fileio import atomic_write_bytes
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who may write anywhere")
        with pytest.raises(OSError) as caught:
            atomic_write_bytes(locked / "dance.bvh", b"data")
        assert caught.value.filename == str(locked / "dance.bvh")
    finally:
        locked.chmod(0o700)
