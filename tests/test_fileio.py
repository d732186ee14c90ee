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
