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


# -- the 30 Tzanetakis features (Tzanetakis & Cook 2002), per segment ------------------------------------
TZ_HOP = 512  # 23 ms analysis frames at 22050 Hz, as in the original
TZ_TIMBRE = ("centroid", "rolloff", "flux", "rms")
TZ_NAMES = ([f"{k}_{s}" for k in TZ_TIMBRE for s in ("mean", "var")] + ["zcr_mean"]
            + [f"mfcc{i}_{s}" for i in range(5) for s in ("mean", "var")]
            + ["beat_A0", "beat_A1", "beat_RA", "beat_P1", "beat_P2", "beat_SUM"]
            + ["pitch_FA0", "pitch_UP0", "pitch_FP0", "pitch_IPO1", "pitch_SUM"])
BPM_RANGE = (40.0, 200.0)
MIDI_LOW, N_NOTES = 24, 84  # C1 .. B7


def _span_stats(values: np.ndarray, rate: float, spans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance [S, D] of frames [F, D] within spans [S, 2] (s), from prefix sums."""
    mean = span_means(values, rate, spans)
    return mean, np.maximum(span_means(values ** 2, rate, spans) - mean ** 2, 0.0)


def beat_histogram(onset: np.ndarray, rate: float, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Autocorrelation of the onset envelope [N] (``rate`` frames/s) at tempi 40-200 bpm within each
    window [S, 2] (s): (bpm [L], histogram [S, L]), each row divided by its lag-0 value and weighted
    by librosa's tempo prior (log-normal around 120 bpm, one octave wide), since a steady pulse
    correlates as well at twice its period as at its period."""
    from scipy.ndimage import gaussian_filter1d
    lags = np.unique(np.round(60.0 * rate / np.linspace(BPM_RANGE[1], BPM_RANGE[0], 200)).astype(int))
    # smoothed, so a period that falls between two integer lags still correlates at both
    x = gaussian_filter1d(onset - onset.mean(), 2.0)
    a = np.clip(np.round(windows[:, 0] * rate).astype(int), 0, len(x) - 1)
    b = np.clip(np.round(windows[:, 1] * rate).astype(int), a + 1, len(x))
    energy = np.concatenate([[0.0], np.cumsum(x * x)])
    zero = np.maximum(energy[b] - energy[a], 1e-12)
    hist = np.zeros((len(windows), len(lags)))
    for k, lag in enumerate(lags):
        prod = np.concatenate([[0.0], np.cumsum(x[:-lag] * x[lag:])])
        hist[:, k] = prod[np.clip(b - lag, a, len(prod) - 1)] - prod[a]
    bpm = 60.0 * rate / lags
    prior = np.exp(-0.5 * np.log2(bpm / 120.0) ** 2)
    return bpm, np.maximum(hist / zero[:, None], 0.0) * prior


def _two_peaks(bins: np.ndarray, hist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices [S, 2] of each row's two highest local maxima (the highest bin when there is one)."""
    peak = np.zeros_like(hist, dtype=bool)
    peak[:, 1:-1] = (hist[:, 1:-1] >= hist[:, :-2]) & (hist[:, 1:-1] > hist[:, 2:])
    masked = np.where(peak, hist, -1.0)
    order = np.argsort(-masked, axis=1)[:, :2]
    valid = np.take_along_axis(masked, order, axis=1) >= 0
    order = np.where(valid, order, np.argmax(hist, axis=1)[:, None])
    return order, valid


def tzanetakis_features(y: np.ndarray, sr: int, spans: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """The 30 features [S, 30] (``TZ_NAMES``) of samples ``y``: timbre over each span [S, 2] (s),
    beat and pitch histograms over each window [S, 2] (s; e.g. 16 beats around the span).

    Timbre: means and variances over 23 ms frames of spectral centroid, roll-off (0.85),
    flux (L2 norm of the rise of the sum-normalised spectrum) and RMS; the mean
    zero-crossing rate; means and variances of MFCC 0-4. Beat histogram: the onset
    envelope's autocorrelation over tempi 40-200 bpm (``beat_histogram``); A0, A1 the
    two highest peaks divided by the histogram's sum, RA = A1 / A0, P1 and P2 their
    tempi in bpm, SUM the histogram's mean. Pitch histogram: per frame the three
    strongest constant-Q notes (C1-B7, weighted by magnitude) accumulated over the
    window; unfolded over MIDI notes, folded onto the 12 pitch classes in
    circle-of-fifths order; FA0 the folded maximum's share, UP0 the unfolded peak's
    MIDI note, FP0 the folded peak's index (0 = C, 1 = G, ...), IPO1 the distance
    between the two highest folded bins (in fifths), SUM the mean weight per frame.
    """
    import librosa
    spans, windows = np.atleast_2d(spans), np.atleast_2d(windows)
    rate = sr / TZ_HOP
    S = np.abs(librosa.stft(y, n_fft=1024, hop_length=TZ_HOP))
    norm = S / np.maximum(S.sum(axis=0, keepdims=True), 1e-12)
    timbre = np.stack([librosa.feature.spectral_centroid(S=S, sr=sr)[0],
                       librosa.feature.spectral_rolloff(S=S, sr=sr, roll_percent=0.85)[0],
                       np.sqrt((np.maximum(np.diff(norm, axis=1, prepend=norm[:, :1]), 0) ** 2).sum(axis=0)),
                       librosa.feature.rms(S=S, frame_length=1024)[0]], axis=1)
    zcr = librosa.feature.zero_crossing_rate(y, frame_length=1024, hop_length=TZ_HOP)[0][:len(timbre), None]
    mfcc = librosa.feature.mfcc(S=librosa.power_to_db(librosa.feature.melspectrogram(S=S ** 2, sr=sr)),
                                n_mfcc=5).T
    t_mean, t_var = _span_stats(timbre, rate, spans)
    m_mean, m_var = _span_stats(mfcc, rate, spans)
    z_mean = span_means(zcr, rate, spans)
    timbre_out = np.concatenate([np.stack([t_mean, t_var], axis=2).reshape(len(spans), -1), z_mean,
                                 np.stack([m_mean, m_var], axis=2).reshape(len(spans), -1)], axis=1)

    onset = librosa.onset.onset_strength(S=librosa.power_to_db(librosa.feature.melspectrogram(S=S ** 2, sr=sr)), sr=sr)
    bpm, hist = beat_histogram(onset, rate, windows)
    total = np.maximum(hist.sum(axis=1), 1e-12)
    peaks, _ = _two_peaks(bpm, hist)
    a0, a1 = (np.take_along_axis(hist, peaks[:, i:i + 1], axis=1)[:, 0] / total for i in (0, 1))
    beat_out = np.stack([a0, a1, a1 / np.maximum(a0, 1e-12), bpm[peaks[:, 0]], bpm[peaks[:, 1]],
                         hist.mean(axis=1)], axis=1)

    C = np.abs(librosa.cqt(y, sr=sr, hop_length=TZ_HOP, fmin=librosa.midi_to_hz(MIDI_LOW), n_bins=N_NOTES))
    top = np.argpartition(C, -3, axis=0)[-3:]  # [3, F] the three strongest notes per frame
    weights = np.zeros_like(C)
    np.put_along_axis(weights, top, np.take_along_axis(C, top, axis=0), axis=0)
    unfolded = span_means(weights.T, rate, windows)  # [S, 84] mean weight per frame and note
    classes = (np.arange(N_NOTES) + MIDI_LOW) % 12
    fifths = (7 * classes) % 12
    folded = np.zeros((len(windows), 12))
    for c in range(12):
        folded[:, c] = unfolded[:, fifths == c].sum(axis=1)
    f_total = np.maximum(folded.sum(axis=1), 1e-12)
    f_order = np.argsort(-folded, axis=1)
    pitch_out = np.stack([folded[np.arange(len(windows)), f_order[:, 0]] / f_total,
                          MIDI_LOW + np.argmax(unfolded, axis=1), f_order[:, 0],
                          (f_order[:, 1] - f_order[:, 0]) % 12, unfolded.sum(axis=1)], axis=1)
    return np.concatenate([timbre_out, beat_out, pitch_out], axis=1).astype(float)


def beat_windows(spans: np.ndarray, beats: np.ndarray, n_beats: int = 16) -> np.ndarray:
    """[S, 2] windows of ``n_beats`` beats (the median beat period of ``beats``) centred on each span [S, 2]."""
    period = float(np.median(np.diff(beats))) if len(beats) > 1 else 0.5
    centre = np.asarray(spans, float).mean(axis=1)
    half = 0.5 * n_beats * period
    return np.stack([np.maximum(centre - half, 0.0), centre + half], axis=1)


def song_tzanetakis(path: str | os.PathLike, spans: np.ndarray, windows: np.ndarray,
                    use_cache: bool = True) -> np.ndarray:
    """``tzanetakis_features`` [S, 30] of a song file's spans, cached by the file's content and the spans."""
    path = Path(path)
    key = cache.content_key(path, FEATURES_VERSION + b"-tz", np.ascontiguousarray(spans, float).tobytes(),
                            np.ascontiguousarray(windows, float).tobytes())
    stored = cache.load_arrays("tzanetakis", key) if use_cache else None
    if stored is not None and "features" in stored:
        return stored["features"]
    out = tzanetakis_features(load_audio(path), SAMPLE_RATE, spans, windows)
    if use_cache:
        cache.save_arrays("tzanetakis", key, {"features": out})
    return out
