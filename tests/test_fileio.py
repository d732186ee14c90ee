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
