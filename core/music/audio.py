"""Decoding audio files to mono float arrays."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np

from ..errors import AudioError

SAMPLE_RATE = 22050


def load_audio(path: str | os.PathLike, sr: int = SAMPLE_RATE) -> np.ndarray:
    """Decode a song to mono float32 samples at ``sr`` Hz.

    soundfile decodes WAV, FLAC, OGG, MP3 and Opus; other containers (M4A/AAC...)
    go through the ffmpeg binary that imageio-ffmpeg ships.
    """
    path = Path(path)
    if not path.is_file():
        raise AudioError(f"{path}: no such file")
    import soundfile as sf
    try:
        data, native_sr = sf.read(str(path), dtype="float32", always_2d=True)
        y = data.mean(axis=1)
    except (sf.LibsndfileError, RuntimeError, TypeError):
        y, native_sr = _decode_with_ffmpeg(path, sr), sr
    if y.size == 0:
        raise AudioError(f"{path}: holds no audio samples")
    if native_sr != sr:
        import librosa
        y = librosa.resample(y, orig_sr=native_sr, target_sr=sr)
    return np.ascontiguousarray(y, dtype=np.float32)


def _decode_with_ffmpeg(path: Path, sr: int) -> np.ndarray:
    import imageio_ffmpeg
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "f32le",
           "-ac", "1", "-ar", str(sr), "-"]
    proc = subprocess.run(cmd, capture_output=True)
    if proc.returncode != 0:
        reason = proc.stderr.decode(errors="replace").strip().splitlines()
        raise AudioError(f"{path}: not a readable audio file ({reason[-1] if reason else 'unknown format'})")
    return np.frombuffer(proc.stdout, dtype=np.float32)
