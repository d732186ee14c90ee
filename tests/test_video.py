"""Offscreen rendering (EGL, llvmpipe without a GPU) and MP4 export."""
import subprocess

import imageio_ffmpeg
import numpy as np
import pytest

from core.errors import ChoreoError
from core.export.video import ExportCancelled, export_video, render_frames
from core.render.renderer import CLEAR_COLOR


@pytest.fixture(scope="module")
def short_dance(demo_library):
    return demo_library.dances[2].motion.frames(0, 45)  # 1.5 s at 30 fps


def test_frames_show_the_dancer_on_the_clear_colour(short_dance):
    frame = next(render_frames(short_dance, (320, 240), 30.0))
    clear = np.round(np.array(CLEAR_COLOR) * 255)
    differs = np.abs(frame.astype(int) - clear).sum(axis=2) > 30
    assert frame.shape == (240, 320, 3)
    assert 0.02 < differs.mean() < 0.9
    # the dancer stands in the middle of the picture
    cols = np.flatnonzero((np.abs(frame.astype(int) - [242, 158, 64]).sum(axis=2) < 120).any(axis=0))
    assert len(cols) and 80 < cols.mean() < 240


def current_egl_context():
    import ctypes
    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetCurrentContext.restype = ctypes.c_void_p
    return egl.eglGetCurrentContext()


@pytest.mark.parametrize("read", ["every frame", "one frame"])  # or stopped early, as a cancelled export
def test_rendering_leaves_no_gl_context_current_on_its_thread(short_dance, read):
    """moderngl's release leaves its destroyed EGL context current; a Qt window's GL context made
    current on that thread afterwards fails, and the studio's viewport stays blank."""
    frames = render_frames(short_dance, (64, 48), 30.0)
    if read == "every frame":
        assert len(list(frames)) == 45
    else:
        next(frames)
        assert current_egl_context()
        frames.close()
    assert current_egl_context() is None


def test_export_writes_every_frame_and_the_song(short_dance, write_click, tmp_path):
    out = tmp_path / "dance.mp4"
    export_video(short_dance, out, write_click(seconds=3.0), size=(320, 240), fps=30.0)
    n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n_frames == 45
    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out)], capture_output=True, text=True).stderr
    assert "Audio: aac" in info and "Video: h264" in info


def test_cancelled_export_leaves_no_file(short_dance, tmp_path):
    out = tmp_path / "dance.mp4"
    with pytest.raises(ExportCancelled):
        export_video(short_dance, out, None, size=(160, 120), progress=lambda f: f < 0.3)
    assert list(tmp_path.iterdir()) == []


def test_odd_sizes_are_refused(short_dance, tmp_path):
    with pytest.raises(ChoreoError, match="even"):
        export_video(short_dance, tmp_path / "x.mp4", size=(321, 240))
