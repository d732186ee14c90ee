import os
import time

import pytest

from core import cache


@pytest.fixture
def files(tmp_path):
    paths = [tmp_path / "a.bvh", tmp_path / "b.json"]
    paths[0].write_bytes(b"x" * 1000)
    paths[1].write_bytes(b"{}")
    return paths


def test_a_remembered_key_is_the_content_key(files):
    parts = [b"version 1", files[0], b"a.bvh", files[1]]
    assert cache.remembered_key(*parts) == cache.content_key(*parts)


def test_files_unchanged_since_their_key_was_made_are_not_read_again(files, monkeypatch):
    monkeypatch.setattr(cache, "FRESH_SECONDS", 0.02)
    time.sleep(0.05)
    key = cache.remembered_key(b"v", *files)
    monkeypatch.setattr(cache, "content_key", lambda *parts: pytest.fail("the files were read again"))
    assert cache.remembered_key(b"v", *files) == key


def test_other_bytes_make_another_key(files, monkeypatch):
    monkeypatch.setattr(cache, "FRESH_SECONDS", 0.02)
    time.sleep(0.05)
    assert cache.remembered_key(b"v1", *files) != cache.remembered_key(b"v2", *files)


def test_a_file_rewritten_to_the_same_size_and_modification_time_gets_a_new_key(files, monkeypatch):
    """The change time moves with any rewrite, and no program can set it back."""
    monkeypatch.setattr(cache, "FRESH_SECONDS", 0.02)
    time.sleep(0.05)
    before = os.stat(files[0])
    old = cache.remembered_key(*files)
    files[0].write_bytes(b"y" * 1000)
    os.utime(files[0], ns=(before.st_atime_ns, before.st_mtime_ns))
    time.sleep(0.05)
    assert os.stat(files[0]).st_mtime_ns == before.st_mtime_ns
    assert cache.remembered_key(*files) == cache.content_key(*files) != old


def test_a_file_changed_a_moment_ago_is_not_remembered(files):
    """Its times could stay the same through another change within one tick of the file clock."""
    memos = cache.cache_dir() / "keys"
    before = set(memos.iterdir()) if memos.is_dir() else set()
    cache.remembered_key(*files)
    assert (set(memos.iterdir()) if memos.is_dir() else set()) == before


def test_raw_arrays_come_back_equal_in_their_dtypes():
    import numpy as np
    arrays = {"src": np.arange(12, dtype=np.intp).reshape(3, 4), "cost": np.linspace(0, 1, 5, dtype=np.float32)}
    cache.save_raw_arrays("test", "round-trip", arrays)
    back = cache.load_raw_arrays("test", "round-trip")
    assert set(back) == set(arrays) and all(np.array_equal(back[k], a) and back[k].dtype == a.dtype
                                             for k, a in arrays.items())
    cache.save_raw_arrays("test", "round-trip", {"src": arrays["src"][:1]})  # replaced whole
    assert set(cache.load_raw_arrays("test", "round-trip")) == {"src"}


def test_an_interrupted_save_of_raw_arrays_leaves_nothing_behind_the_next():
    import numpy as np
    orphan = cache.cache_dir() / "test" / ".interrupted.abc123.tmp"
    orphan.mkdir(parents=True)
    (orphan / "a.npy").write_bytes(b"half")
    cache.save_raw_arrays("test", "interrupted", {"a": np.arange(3)})
    assert not orphan.exists() and list(cache.load_raw_arrays("test", "interrupted")["a"]) == [0, 1, 2]


def test_a_truncated_raw_array_is_no_entry():
    import numpy as np
    cache.save_raw_arrays("test", "truncated", {"a": np.arange(1000.0)})
    path = cache.cache_dir() / "test" / "truncated" / "a.npy"
    path.write_bytes(path.read_bytes()[:500])
    assert cache.load_raw_arrays("test", "truncated") is None
    assert cache.load_raw_arrays("test", "absent") is None
