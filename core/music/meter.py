"""Meter detection: 3 or 4 beats per bar, from how the music repeats and where it is accented.

Two kinds of evidence, both over the beats the tracker found:

- repetition: each beat's rhythm profile (onset strength in three bands at four
  sub-beat positions) is compared with the beat one or two bars later. A bar of
  m beats repeats at lags m and 3m, not at the other meter's lags (4 and 8 for
  3/4; 3 and 9 for 4/4: lags 6 and 12 are skipped because music in 4 often
  repeats every 2 beats). r(m) = 1 - mean distance at m's lags / mean distance
  at lags 1..12.
- accent: a(m) = how much the most accented of m beat phases stands out from
  the mean accent (relative), where the accent is a per-beat downbeat strength
  (low-frequency onset energy, or a learned tracker's downbeat activation).

evidence(m) = r(m) + 0.5 a(m); the meter is the larger, and the confidence
tanh(margin / 0.3) in [0, 1): 0 when the two are equal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METERS = (3, 4)
REPEAT_LAGS = {3: (3, 9), 4: (4, 8)}
MAX_LAG = 12
ACCENT_WEIGHT = 0.5
CONFIDENCE_SCALE = 0.3
SUBDIVISIONS = 4


@dataclass(frozen=True)
class MeterEstimate:
    """beats_per_bar, confidence in [0, 1), and the evidence for each meter."""

    beats_per_bar: int
    confidence: float
    evidence: dict[int, float]


def rhythm_profiles(band_onsets: np.ndarray, beat_frames: np.ndarray) -> np.ndarray:
    """Per-beat rhythm profiles [N-1, B * 4] from onset strength ``band_onsets`` [B, F].

    Each beat interval is sampled at four evenly spaced sub-beat positions; each
    column is scaled to unit standard deviation so no band dominates.
    """
    beat_frames = np.asarray(beat_frames, dtype=int)
    starts, lengths = beat_frames[:-1], np.diff(beat_frames)
    cols = [band_onsets[:, np.clip(starts + (lengths * k) // SUBDIVISIONS, 0, band_onsets.shape[1] - 1)]
            for k in range(SUBDIVISIONS)]
    profiles = np.concatenate(cols, axis=0).T
    return profiles / (profiles.std(axis=0) + 1e-9)


def lag_distances(profiles: np.ndarray, max_lag: int = MAX_LAG) -> np.ndarray:
    """Mean Euclidean distance [max_lag] between profiles ``L`` beats apart, L = 1..max_lag."""
    return np.array([np.linalg.norm(profiles[lag:] - profiles[:-lag], axis=1).mean()
                     if lag < len(profiles) else np.nan for lag in range(1, max_lag + 1)])


def accent_contrast(accent: np.ndarray, beats_per_bar: int) -> float:
    """(mean accent of the strongest phase - mean accent) / mean accent, over whole bars."""
    n = len(accent) // beats_per_bar * beats_per_bar
    if n == 0:
        return 0.0
    whole = accent[:n]
    mean = float(whole.mean())
    if mean <= 0:
        return 0.0
    return float((whole.reshape(-1, beats_per_bar).mean(axis=0).max() - mean) / mean)


def meter_evidence(profiles: np.ndarray, accent: np.ndarray) -> dict[int, float]:
    """evidence(m) for m in ``METERS`` (see the module docstring)."""
    distances = lag_distances(profiles)
    overall = float(np.nanmean(distances)) if np.isfinite(distances).any() else 0.0
    out = {}
    for m in METERS:
        at = distances[[lag - 1 for lag in REPEAT_LAGS[m]]]
        repeat = 1.0 - float(np.nanmean(at)) / overall if overall > 0 and np.isfinite(at).any() else 0.0
        out[m] = repeat + ACCENT_WEIGHT * accent_contrast(accent, m)
    return out


def detect_meter(profiles: np.ndarray, accent: np.ndarray, choice: int | None = None) -> MeterEstimate:
    """The meter with the larger evidence, or ``choice`` (a tracker's own decision) when given.

    With ``choice`` the confidence is that of the evidence agreeing with it, 0 when it disagrees.
    """
    evidence = meter_evidence(profiles, accent)
    best = max(METERS, key=lambda m: evidence[m]) if choice is None else choice
    other = METERS[1] if best == METERS[0] else METERS[0]
    margin = evidence.get(best, 0.0) - evidence[other]
    return MeterEstimate(best, float(np.tanh(max(margin, 0.0) / CONFIDENCE_SCALE)), evidence)
