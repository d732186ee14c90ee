"""Tempo sanity: score a tracker's tempo against its octave and 2:3 / 3:2 alternatives.

A beat tracker that follows an onset envelope often locks onto half or double
the tempo, or onto a 2:3 relation (113 bpm for a 170 bpm song). Each candidate
tempo is tracked again with the tempo fixed, and its beats are scored by how
well they explain the onset envelope:

- precision: the mean envelope peak near each beat, relative to the envelope's
  95th percentile (a grid too fast puts beats where nothing sounds);
- recall: the share of onset-peak strength within two frames of a beat (a grid
  too slow leaves half the hits between its beats); its square root is used, so
  a grid that is also on every off-beat does not win by recall alone;
- prior: a log-normal preference for dance tempi, centred on 115 bpm with a
  spread of 0.9 octave.

score = precision * sqrt(recall) * prior.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEMPO_RATIOS = (1.0, 2.0, 0.5, 2.0 / 3.0, 1.5)
PRIOR_BPM = 115.0
PRIOR_OCTAVES = 0.9
BPM_RANGE = (55.0, 215.0)
NEAR_FRAMES = 2


@dataclass(frozen=True)
class TempoCandidate:
    """One tempo hypothesis: bpm, its beat frames [N] and the terms of its score."""

    bpm: float
    beat_frames: np.ndarray
    precision: float
    recall: float
    prior: float

    @property
    def score(self) -> float:
        return self.precision * np.sqrt(self.recall) * self.prior


def tempo_prior(bpm: float) -> float:
    """Preference for ``bpm`` as a dance tempo, 1 at ``PRIOR_BPM``."""
    return float(np.exp(-0.5 * (np.log2(bpm / PRIOR_BPM) / PRIOR_OCTAVES) ** 2))


def onset_peaks(envelope: np.ndarray) -> np.ndarray:
    """Frames of the local maxima of ``envelope`` [F] above a tenth of its 95th percentile."""
    import librosa
    top = float(np.percentile(envelope, 95))
    return librosa.util.peak_pick(envelope, pre_max=3, post_max=3, pre_avg=10, post_avg=10,
                                  delta=0.1 * top, wait=3)


def grid_fit(envelope: np.ndarray, beat_frames: np.ndarray, peaks: np.ndarray) -> tuple[float, float]:
    """(precision, recall) of ``beat_frames`` [N] against ``envelope`` [F] and its ``peaks``."""
    n = len(envelope)
    if len(beat_frames) == 0 or n == 0:
        return 0.0, 0.0
    near = np.clip(np.asarray(beat_frames)[:, None] + np.arange(-NEAR_FRAMES, NEAR_FRAMES + 1), 0, n - 1)
    top = max(float(np.percentile(envelope, 95)), 1e-12)
    precision = float(np.minimum(envelope[near].max(axis=1) / top, 1.0).mean())
    covered = np.zeros(n, dtype=bool)
    covered[near.ravel()] = True
    total = float(envelope[peaks].sum())
    recall = float(envelope[peaks][covered[peaks]].sum() / total) if total > 0 else 0.0
    return precision, recall


def tempo_candidates(envelope: np.ndarray, sr: int, hop: int, bpm: float) -> list[TempoCandidate]:
    """``bpm`` and its alternatives (x2, /2, x2/3, x3/2) within ``BPM_RANGE``, best score first.

    envelope : onset strength [F] at ``sr / hop`` frames per second
    """
    import librosa
    peaks = onset_peaks(envelope)
    out = []
    for ratio in TEMPO_RATIOS:
        candidate = bpm * ratio
        if not BPM_RANGE[0] <= candidate <= BPM_RANGE[1]:
            continue
        _, frames = librosa.beat.beat_track(onset_envelope=envelope, sr=sr, hop_length=hop, bpm=candidate)
        frames = np.asarray(frames, dtype=int)
        precision, recall = grid_fit(envelope, frames, peaks)
        out.append(TempoCandidate(candidate, frames, precision, recall, tempo_prior(candidate)))
    return sorted(out, key=lambda c: -c.score)
