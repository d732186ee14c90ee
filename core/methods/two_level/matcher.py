"""The low-level feature matcher: from a predicted embedding to one library word.

1. The synonym cluster whose mean is nearest the prediction; then the next nearest,
   while a cluster has no admissible word.
2. Within it, only words whose length lies within LENGTH_RANGE (70 %-125 %) of the
   length the song's tempo prefers: the beats the word spans in its source dance
   times the song's beat period. A dance recorded at half or double the song's tempo
   counts its beats at the song's octave (the word then spans half or twice as many).
3. Among those, the word whose LMA features are nearest the expected ones,
   f_LMA(E_next) = (sum of the last LMA_HISTORY words' features) / (sum of their music
   energies) * E_next, each feature scaled by its spread over the library; with no
   history yet, the word whose embedding is nearest the prediction.
"""
from __future__ import annotations

import numpy as np

from .vocabulary import Vocabulary

LENGTH_RANGE = (0.70, 1.25)
LMA_HISTORY = 6
OCTAVES = np.array([0.5, 1.0, 2.0])


def length_ratios(vocab: Vocabulary, seconds: np.ndarray, song_beat: float) -> tuple[np.ndarray, np.ndarray]:
    """Per word: its length over the length the song prefers, at the beat octave nearest 1,
    and the beats it spans at that octave ([W] each)."""
    raw = seconds / (vocab.beats * song_beat)
    octave = OCTAVES[np.argmin(np.abs(np.log(raw[:, None] / OCTAVES[None])), axis=1)]
    return raw / octave, vocab.beats * octave


def expected_lma(history_lma: np.ndarray, history_energy: np.ndarray, next_energy: float) -> np.ndarray | None:
    """f_LMA(E_next) from the last words' LMA features [h, 16] and music energies [h]."""
    if len(history_lma) == 0 or history_energy[-LMA_HISTORY:].sum() <= 0:
        return None
    return history_lma[-LMA_HISTORY:].sum(axis=0) / history_energy[-LMA_HISTORY:].sum() * next_energy


def match(vocab: Vocabulary, predicted: np.ndarray, ratios: np.ndarray, expected: np.ndarray | None,
          allowed: np.ndarray) -> int:
    """The chosen word (see the module docstring), or -1 when no word is admissible."""
    admissible = allowed & (ratios >= LENGTH_RANGE[0]) & (ratios <= LENGTH_RANGE[1])
    for c in np.argsort(((vocab.means - predicted) ** 2).sum(axis=1)):
        pool = np.flatnonzero(admissible & (vocab.cluster == c))
        if len(pool):
            if expected is None:
                return int(pool[np.argmin(((vocab.embedding[pool] - predicted) ** 2).sum(axis=1))])
            spread = vocab.lma.std(axis=0) + 1e-9
            return int(pool[np.argmin((((vocab.lma[pool] - expected) / spread) ** 2).sum(axis=1))])
    return -1
