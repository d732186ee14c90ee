import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

# every test run gets its own cache and studio settings, so nothing leaks in from earlier runs
os.environ.setdefault("CHOREO_CACHE", tempfile.mkdtemp(prefix="choreo-test-cache-"))
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="choreo-test-config-")
# most tests are about other things than the tracker; the learned one runs in its own tests
os.environ.setdefault("CHOREO_BEAT_TRACKER", "librosa")


def pytest_configure(config):
    """Qt windows need an X server for OpenGL (llvmpipe); start a private Xvfb when there is no display."""
    if not os.environ.get("DISPLAY") and shutil.which("Xvfb"):
        read, write = os.pipe()
        proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                                pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(write)
        with os.fdopen(read) as fh:
            number = fh.readline().strip()
        if number:
            os.environ["DISPLAY"] = f":{number}"
            config._xvfb = proc
        else:
            proc.kill()
    os.environ["QT_QPA_PLATFORM"] = "xcb"
    from PySide6.QtGui import QSurfaceFormat
    from app.main import gl_format
    QSurfaceFormat.setDefaultFormat(gl_format())


def pytest_unconfigure(config):
    proc = getattr(config, "_xvfb", None)
    if proc is not None:
        proc.terminate()
        proc.wait(timeout=10)


SHARED_BVH = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh"
SR = 22050


def shared_files():
    return sorted(SHARED_BVH.glob("*/*.bvh")) if SHARED_BVH.is_dir() else []


@pytest.fixture
def shared_bvh_dir():
    if not SHARED_BVH.is_dir():
        pytest.skip("../shared/data/bvh is not present")
    return SHARED_BVH


def click_track(bpm: float = 120.0, seconds: float = 16.0, beats_per_bar: int = 4, pickup: int = 0,
                sr: int = SR) -> np.ndarray:
    """Kicks on every beat, louder on each bar's first beat; ``pickup`` beats come before bar 0."""
    y = np.zeros(int(seconds * sr))
    t = np.arange(int(0.12 * sr)) / sr
    kick = np.sin(2 * np.pi * (60 + 80 * np.exp(-t * 40)) * t) * np.exp(-t * 30)
    for i, b in enumerate(np.arange(0.0, seconds - 0.2, 60.0 / bpm)):
        start = int(b * sr)
        y[start:start + len(kick)] += kick * (1.0 if (i - pickup) % beats_per_bar == 0 else 0.35)
    return (0.8 * y / np.abs(y).max()).astype(np.float32)


@pytest.fixture
def write_click(tmp_path):
    import soundfile as sf

    def write(name="click.wav", **kw):
        path = tmp_path / name
        sf.write(str(path), click_track(**kw), SR)
        return path
    return write


@pytest.fixture(scope="session")
def demo_library():
    from core.library import load_library
    from resources.demo import demo_library_path
    return load_library(demo_library_path())


@pytest.fixture(scope="session")
def demo_song_path():
    from resources.demo import demo_song
    return demo_song()


@pytest.fixture
def window(qtbot, demo_library):
    """The studio on the built-in demo, shown and ready (song analysed, dance generated)."""
    from app.main import make_project
    from app.window import MainWindow
    w = MainWindow(make_project(None))
    w.show()
    w.activateWindow()  # as the window manager does for a newly opened window
    qtbot.waitUntil(lambda: w.ready and w.isActiveWindow(), timeout=60000)
    yield w
    # closed here rather than by qtbot.addWidget, which closes first: with edits left
    # the unsaved-changes question would wait for an answer
    w.undo.setClean()
    w.close()
    w.deleteLater()


@pytest.fixture
def unloaded(monkeypatch):
    """``core.kernels`` as before its compiled loops are loaded (the numpy code runs)."""
    from core import kernels
    for name in ("_lower", "_least_grouped", "_least_into", "_unlisted", "_join_costs", "_world", "_pushed"):
        monkeypatch.setattr(kernels, name, None)


@pytest.fixture(params=["compiled", "numpy"])
def loops(request):
    """The layer steps with the compiled loops loaded (``core.kernels``), or before they are."""
    from core import kernels
    if request.param == "compiled":
        assert kernels.wait_until_loaded()
    else:
        request.getfixturevalue("unloaded")
