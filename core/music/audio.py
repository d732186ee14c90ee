"""Decoding audio files: mono at the analysis rate, or the channels at their own rate for playback."""
from __future__ import annotations

import logging
import os
import subprocess
from pathlib import Path

import numpy as np

from ..errors import AudioError
from ..fileio import not_a_file

SAMPLE_RATE = 22050
log = logging.getLogger("choreo")


def decode(path: str | os.PathLike, sr: int = SAMPLE_RATE) -> tuple[np.ndarray, int]:
    """A song's samples [n, channels] float32 and their rate, checked.

    soundfile decodes WAV, FLAC, OGG, MP3 and Opus at the file's own rate; other
    containers (M4A/AAC...) go through the ffmpeg binary that imageio-ffmpeg ships,
    in stereo at ``sr`` Hz.
    """
    path = Path(path)
    why = not_a_file(path)
    if why:
        raise AudioError(f"{path}: {why}")
    import soundfile as sf
    try:
        data, native_sr = sf.read(str(path), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, TypeError):
        data, native_sr = _decode_with_ffmpeg(path, sr).reshape(-1, 2), sr
    if data.size == 0:
        raise AudioError(f"{path}: holds no audio samples")
    bad = int(np.count_nonzero(~np.isfinite(data)))
    if bad:
        raise AudioError(f"{path}: {bad} samples are not numbers (NaN or infinity); the file is damaged")
    declared = declared_seconds(path)
    if declared is not None and len(data) / native_sr < declared - 0.1:
        log.warning("%s: only %.1f s of the declared %.1f s could be decoded; the rest is ignored",
                    path, len(data) / native_sr, declared)
    return data, int(native_sr)


def load_audio(path: str | os.PathLike, sr: int = SAMPLE_RATE) -> np.ndarray:
    """Decode a song to mono float32 samples at ``sr`` Hz (for analysis)."""
    data, native_sr = decode(path, sr)
    return resample(mono(data, Path(path)), native_sr, sr)


def load_playback(path: str | os.PathLike) -> tuple[np.ndarray, int]:
    """A song for listening: samples [n, 1 or 2] (stereo stays stereo, more channels keep the
    front pair) at the file's own rate; ``resample`` them to the output device's rate."""
    data, native_sr = decode(path)
    return np.ascontiguousarray(data[:, :2]), native_sr


def resample(y: np.ndarray, orig_sr: int, target_sr: int) -> np.ndarray:
    """Samples [n] or [n, channels] from one rate to another (soxr's high quality, via librosa)."""
    if orig_sr != target_sr:
        import librosa
        y = librosa.resample(y, orig_sr=orig_sr, target_sr=target_sr, axis=0, res_type="soxr_hq")
    return np.ascontiguousarray(y, dtype=np.float32)


def mono(data: np.ndarray, path: Path) -> np.ndarray:
    """Samples [n, channels] -> [n]: the mean, unless the channels cancel out in it (then the loudest)."""
    y = data.mean(axis=1)
    if data.shape[1] > 1:
        level = np.sqrt((data.astype(np.float64) ** 2).mean(axis=0))
        if level.max() > 0 and np.sqrt((y.astype(np.float64) ** 2).mean()) < 0.1 * level.max():
            log.warning("%s: the channels cancel out when mixed to mono; using channel %d alone",
                        path, int(np.argmax(level)) + 1)
            return np.ascontiguousarray(data[:, int(np.argmax(level))])
    return y


def declared_seconds(path: Path) -> float | None:
    """The length a file's header declares, where it says one: the data chunk of a WAV file,
    the stream info of FLAC and others (libsndfile); None when unknown."""
    import soundfile as sf
    try:
        info = sf.info(str(path))
    except (sf.LibsndfileError, RuntimeError, TypeError):
        return None
    if info.format == "WAV":
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        at = head.find(b"data", 12)
        block = info.channels * max(1, _bytes_per_sample(info.subtype))
        if at >= 0 and at + 8 <= len(head):
            size = int.from_bytes(head[at + 4:at + 8], "little")
            if 0 < size < 0xFFFFFFFF:
                return size / block / info.samplerate
    return info.frames / info.samplerate if info.frames > 0 else None


def _bytes_per_sample(subtype: str) -> int:
    return {"PCM_U8": 1, "PCM_S8": 1, "PCM_16": 2, "PCM_24": 3, "PCM_32": 4, "FLOAT": 4, "DOUBLE": 8}.get(subtype, 2)


def _decode_with_ffmpeg(path: Path, sr: int) -> np.ndarray:
    """Interleaved stereo float32 samples at ``sr``."""
    import imageio_ffmpeg
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "f32le",
           "-ac", "2", "-ar", str(sr), "-"]
    proc = subprocess.run(cmd, capture_output=True)
    if proc.returncode != 0:
        reason = proc.stderr.decode(errors="replace").strip().splitlines()
        raise AudioError(f"{path}: not a readable audio file ({reason[-1] if reason else 'unknown format'})")
    return np.frombuffer(proc.stdout, dtype=np.float32)
