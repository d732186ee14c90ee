"""MP4 export: the dance rendered offscreen (EGL) and muxed with the song as AAC."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ChoreoError
from ..motion.kinematics import joint_positions, resample
from ..motion.skeleton import Motion
from ..render import DanceRenderer, contact_flags


# x264's speed preset: on 2 cores 'veryfast' took the whole export from 82 to 97 frames per second
# at 1280x720 against the default 'medium', for a file of the same size at the same quality (crf 15)
X264_PRESET = "veryfast"


class ExportCancelled(ChoreoError):
    pass


def offscreen_context():
    """A standalone OpenGL 3.3+ context with no display (EGL; llvmpipe when there is no GPU)."""
    import moderngl
    try:
        return moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # moderngl raises plain Exceptions for missing EGL
        raise ChoreoError(f"no offscreen OpenGL context (EGL): {exc}") from None


def release_offscreen(ctx) -> None:
    """Release an ``offscreen_context`` and leave no context current on this thread: moderngl's
    release leaves the destroyed EGL context current, and a Qt window's GL context made current on
    the same thread afterwards fails ("Failed to make context current": a blank viewport)."""
    import ctypes
    ctx.release()
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:  # no EGL library by that name: nothing of it can be current
        return
    egl.eglGetCurrentDisplay.restype = ctypes.c_void_p
    egl.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    display = egl.eglGetCurrentDisplay()
    if display:
        egl.eglMakeCurrent(display, None, None, None)


def frame_count(duration: float, fps: float) -> int:
    """Frames of a video of ``duration`` s; the tolerance absorbs BVH frame times rounded to 7 digits."""
    return int(np.floor(duration * fps + 1e-3))


def render_frames(motion: Motion, size: tuple[int, int], fps: float, camera: str = "follow"):
    """Yield RGB frames [h, w, 3] uint8 of the dance at ``fps``."""
    ctx = offscreen_context()
    try:  # released also when the caller stops early (a cancelled export)
        fbo = ctx.simple_framebuffer(size, components=3)
        fbo.use()
        renderer = DanceRenderer(ctx, motion.skeleton)
        times = np.arange(frame_count(motion.duration, fps)) / fps
        positions = joint_positions(resample(motion, times))
        contacts = contact_flags(motion.skeleton, positions, fps)
        cam = renderer.default_camera(positions[:, 0])
        for i, p in enumerate(positions):
            if camera == "follow":
                cam.target = renderer.default_camera(p[:1]).target
            renderer.draw(p, cam, size, None if contacts is None else contacts[i])
            frame = np.frombuffer(fbo.read(components=3), dtype=np.uint8).reshape(size[1], size[0], 3)
            yield frame[::-1]
    finally:
        release_offscreen(ctx)


def export_video(motion: Motion, out: str | os.PathLike, audio: str | os.PathLike | None = None,
                 size: tuple[int, int] = (1280, 720), fps: float = 30.0, camera: str = "follow",
                 progress: Callable[[float], bool | None] | None = None) -> Path:
    """Write an H.264 MP4 (with the song as AAC); ``progress(fraction)`` returning False cancels.

    The file appears under ``out`` only when complete: a failed or cancelled export
    leaves nothing there.
    """
    import imageio_ffmpeg
    out = Path(out)
    if size[0] % 2 or size[1] % 2:
        raise ChoreoError(f"video size {size[0]}x{size[1]} must be even in both directions")
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    n = frame_count(motion.duration, fps)
    writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps, codec="libx264", quality=7,
                                         macro_block_size=2, audio_path=str(audio) if audio else None,
                                         audio_codec="aac" if audio else None,
                                         output_params=["-preset", X264_PRESET] + (["-t", f"{(n + 0.5) / fps:.4f}"] if audio else []))
    try:
        writer.send(None)
        for i, frame in enumerate(render_frames(motion, size, fps, camera)):
            writer.send(np.ascontiguousarray(frame))
            if progress is not None and progress((i + 1) / n) is False:
                raise ExportCancelled(f"{out}: export cancelled")
        writer.close()
        os.replace(tmp, out)
    except BaseException:
        try:
            writer.close()
        except Exception:
            pass
        tmp.unlink(missing_ok=True)
        raise
    return out
