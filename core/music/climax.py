"""Frame-wise musical features and the climax level A'_s(t).

After Sato et al., as used by the authoring paper: the climax combines loudness
(RMS), its rise (delta-RMS), sensory roughness and spectral flux. Each is scaled
to [0, 1] by its 98th percentile over the song, then

    A_s(t) = 0.4 RMS + 0.2 dRMS + 0.2 roughness + 0.2 flux,

smoothed over one second, and A'_s(t) = A_s(t) / max_t A_s(t). Loudness gets the
largest weight because it is the feature listeners follow most reliably.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

CLIMAX_WEIGHTS = {"rms": 0.4, "delta_rms": 0.2, "roughness": 0.2, "flux": 0.2}
N_PEAKS = 12


def spectral_peaks(S: np.ndarray, freqs: np.ndarray, n_peaks: int = N_PEAKS) -> tuple[np.ndarray, np.ndarray]:
    """The ``n_peaks`` strongest spectral peaks of each frame: amplitudes and frequencies [F, n_peaks].

    A peak is a local maximum over frequency, refined by a parabola through the
    log magnitudes of its bin and its two neighbours; frames with fewer peaks
    are padded with amplitude 0.
    """
    log_s = np.log(np.maximum(S, 1e-12))
    peak = np.zeros_like(S, dtype=bool)
    peak[1:-1] = (S[1:-1] > S[:-2]) & (S[1:-1] >= S[2:]) & (S[1:-1] > 0)
    k = min(n_peaks, S.shape[0])
    top = np.argpartition(np.where(peak, S, -1.0), -k, axis=0)[-k:]  # [k, F]
    is_peak = np.take_along_axis(peak, top, axis=0)
    i = np.clip(top, 1, S.shape[0] - 2)
    a, b, c = (np.take_along_axis(log_s, i + d, axis=0) for d in (-1, 0, 1))
    den = a - 2 * b + c
    # a true peak's vertex lies within half a bin of it
    p = np.clip(np.where(np.abs(den) > 1e-12, 0.5 * (a - c) / np.where(den == 0, 1, den), 0.0), -0.5, 0.5)
    bin_hz = freqs[1] - freqs[0]
    f = np.interp(i, np.arange(len(freqs)), freqs) + p * bin_hz
    amp = np.where(is_peak, np.exp(b - 0.25 * (a - c) * p), 0.0)
    return amp.T, f.T


def roughness(S: np.ndarray, freqs: np.ndarray, n_peaks: int = N_PEAKS) -> np.ndarray:
    """Sensory roughness per frame [F] from a magnitude spectrogram S [bins, F] (linear bins ``freqs``).

    Sethares' parametrisation of the Plomp-Levelt dissonance curve, summed over
    all pairs of the ``n_peaks`` strongest spectral peaks of each frame (peaks,
    not bins: the neighbouring bins of one pure tone are no rough pair).
    """
    a, f = spectral_peaks(S, freqs, n_peaks)
    f1, f2 = f[:, :, None], f[:, None, :]
    s = 0.24 / (0.0207 * np.minimum(f1, f2) + 18.96)
    df = np.abs(f2 - f1)
    d = a[:, :, None] * a[:, None, :] * (np.exp(-3.5 * s * df) - np.exp(-5.75 * s * df))
    return 0.5 * d.sum(axis=(1, 2))


def _unit(x: np.ndarray) -> np.ndarray:
    top = np.percentile(x, 98)
    return np.clip(x / top, 0, 1) if top > 0 else np.zeros_like(x)


def climax_curve(rms: np.ndarray, rough: np.ndarray, flux: np.ndarray, frame_rate: float) -> np.ndarray:
    """A'_s(t) [F] in [0, 1] from per-frame RMS, roughness and spectral flux."""
    drms = np.maximum(np.gradient(uniform_filter1d(rms, max(1, int(frame_rate * 0.25)))), 0)
    a = (CLIMAX_WEIGHTS["rms"] * _unit(rms) + CLIMAX_WEIGHTS["delta_rms"] * _unit(drms)
         + CLIMAX_WEIGHTS["roughness"] * _unit(rough) + CLIMAX_WEIGHTS["flux"] * _unit(flux))
    a = uniform_filter1d(a, max(1, int(round(frame_rate))))
    peak = a.max()
    return a / peak if peak > 0 else a


def bar_means(values: np.ndarray, frame_times: np.ndarray, bars: np.ndarray) -> np.ndarray:
    """Mean of a frame-wise curve [F] within each bar [K, 2] -> [K]."""
    csum = np.concatenate([[0.0], np.cumsum(values)])
    i0 = np.searchsorted(frame_times, bars[:, 0])
    i1 = np.maximum(np.searchsorted(frame_times, bars[:, 1]), i0 + 1)
    i1 = np.minimum(i1, len(values))
    i0 = np.minimum(i0, i1 - 1)
    return (csum[i1] - csum[i0]) / (i1 - i0)
