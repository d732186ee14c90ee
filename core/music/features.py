"""The 30-dimensional frame features of music similarity (after Lee, Lee & Park 2012).

Per 62.5 ms frame, frames not overlapping: chromagram (12), spectral flux (1),
spectral centroid (1) and spread (1), MFCC (13), spectral roll-off at 0.85 (1),
zero-crossing rate (1). Units are librosa's (Hz for centroid, spread and
roll-off); ``normalise`` puts every dimension on zero mean and unit variance
over a reference set (the library), which is what distances are taken in.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import cache
from .audio import SAMPLE_RATE, load_audio

FRAME_SECONDS = 0.0625
N_FEATURES = 30
FEATURE_NAMES = ([f"chroma_{i}" for i in range(12)] + ["flux", "centroid", "spread"]
                 + [f"mfcc_{i}" for i in range(13)] + ["rolloff", "zcr"])
FEATURES_VERSION = b"music-frames-1"


def frame_hop(sr: int = SAMPLE_RATE) -> int:
    """Samples per 62.5 ms frame (1378 at 22050 Hz: 62.49 ms)."""
    return int(round(FRAME_SECONDS * sr))


def frame_rate(sr: int = SAMPLE_RATE) -> float:
    """Frames per second of ``frame_features`` at ``sr``."""
    return sr / frame_hop(sr)


def frame_features(y: np.ndarray, sr: int = SAMPLE_RATE) -> np.ndarray:
    """The 30 features [F, 30] (float32) of samples ``y`` [n]; frame k covers samples [k hop, (k + 1) hop)."""
    import librosa
    hop = frame_hop(sr)
    n = len(y) // hop
    if n < 1:
        return np.zeros((0, N_FEATURES), np.float32)
    y = np.asarray(y[:n * hop], np.float32)
    n_fft = int(2 ** np.ceil(np.log2(hop)))
    # librosa centres the hop-long window inside n_fft: pad so that frame k windows exactly its own samples
    lead = (n_fft - hop) // 2
    padded = np.pad(y, (lead, n_fft - hop - lead))
    S = np.abs(librosa.stft(padded, n_fft=n_fft, hop_length=hop, win_length=hop, center=False, window="hann"))[:, :n]
    power = S ** 2
    chroma = librosa.feature.chroma_stft(S=power, sr=sr, n_fft=n_fft)
    # flux: the L2 norm of the rise of the log spectrum (0 for the first frame)
    log_s = np.log1p(S)
    flux = np.sqrt((np.maximum(np.diff(log_s, axis=1, prepend=log_s[:, :1]), 0) ** 2).sum(axis=0))
    centroid = librosa.feature.spectral_centroid(S=S, sr=sr, n_fft=n_fft)[0]
    spread = librosa.feature.spectral_bandwidth(S=S, sr=sr, n_fft=n_fft, centroid=centroid[None])[0]
    mel = librosa.feature.melspectrogram(S=power, sr=sr, n_fft=n_fft, n_mels=40)
    mfcc = librosa.feature.mfcc(S=librosa.power_to_db(mel), n_mfcc=13)
    rolloff = librosa.feature.spectral_rolloff(S=S, sr=sr, n_fft=n_fft, roll_percent=0.85)[0]
    frames = y.reshape(n, hop)
    zcr = (np.abs(np.diff(np.signbit(frames), axis=1)).sum(axis=1) / hop).astype(np.float32)
    out = np.vstack([chroma, flux[None], centroid[None], spread[None], mfcc, rolloff[None], zcr[None]]).T
    return np.nan_to_num(out.astype(np.float32))


def song_frame_features(path: str | os.PathLike, use_cache: bool = True) -> np.ndarray:
    """``frame_features`` [F, 30] of a song file, cached by the file's content."""
    path = Path(path)
    key = cache.content_key(path, FEATURES_VERSION)
    stored = cache.load_arrays("music-frames", key) if use_cache else None
    if stored is not None and stored.get("frames") is not None:
        return stored["frames"]
    frames = frame_features(load_audio(path), SAMPLE_RATE)
    if use_cache:
        cache.save_arrays("music-frames", key, {"frames": frames})
    return frames


def normaliser(reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean [30], std [30]) of reference frames [F, 30]; a constant dimension gets std 1."""
    mean = reference.mean(axis=0)
    std = reference.std(axis=0)
    return mean, np.where(std > 1e-9, std, 1.0)


def span_means(frames: np.ndarray, rate: float, spans: np.ndarray) -> np.ndarray:
    """Mean frame vector [S, D] of frames [F, D] within each span [S, 2] (seconds); one frame at least."""
    csum = np.concatenate([np.zeros((1, frames.shape[1])), np.cumsum(frames, axis=0)])
    i0 = np.clip(np.floor(np.asarray(spans)[:, 0] * rate).astype(int), 0, len(frames) - 1)
    i1 = np.clip(np.ceil(np.asarray(spans)[:, 1] * rate).astype(int), i0 + 1, len(frames))
    return (csum[i1] - csum[i0]) / (i1 - i0)[:, None]
