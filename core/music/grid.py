"""The beat and bar grid of a song."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AudioError


@dataclass(frozen=True)
class BarGrid:
    """Beats and the bars they make.

    Parameters
    ----------
    beats : float array [N], beat times in seconds, increasing
    beats_per_bar : int, the meter (4 for 4/4, 3 for a waltz)
    first_downbeat : int, index into ``beats`` of the first bar's first beat;
        beats before it are a pickup that belongs to no bar
    """

    beats: np.ndarray
    beats_per_bar: int = 4
    first_downbeat: int = 0

    @property
    def n_bars(self) -> int:
        return max(0, (len(self.beats) - 1 - self.first_downbeat) // self.beats_per_bar)

    @property
    def bars(self) -> np.ndarray:
        """[K, 2] start and end time of every complete bar, seconds."""
        idx = self.first_downbeat + self.beats_per_bar * np.arange(self.n_bars + 1)
        t = self.beats[idx]
        return np.stack([t[:-1], t[1:]], axis=1)

    @property
    def downbeats(self) -> np.ndarray:
        return self.bars[:, 0]

    @property
    def tempo(self) -> float:
        """Beats per minute, from the least-squares beat period (robust to frame-quantised beats)."""
        if len(self.beats) < 2:
            return 0.0
        period = np.polyfit(np.arange(len(self.beats)), self.beats, 1)[0]
        return float(60.0 / period)

    def with_meter(self, beats_per_bar: int | None = None, first_downbeat: int | None = None) -> "BarGrid":
        """The same beats with another meter or first downbeat."""
        bpb = self.beats_per_bar if beats_per_bar is None else int(beats_per_bar)
        fd = self.first_downbeat if first_downbeat is None else int(first_downbeat)
        return make_grid(self.beats, bpb, fd)

    def scaled_tempo(self, factor: float) -> "BarGrid":
        """Beats at ``factor`` times the tempo, anchored at the first downbeat (a tempo nudge).

        ``factor`` 2 or 0.5 repairs a tempo octave error.
        """
        anchor = self.beats[self.first_downbeat]
        end = self.beats[-1]
        period = 60.0 / (self.tempo * factor)
        before = np.arange(anchor, self.beats[0] - 1e-9, -period)[::-1]
        after = np.arange(anchor, end + 1e-9, period)
        beats = np.concatenate([before[:-1], after])
        return make_grid(beats, self.beats_per_bar, len(before) - 1)


def make_grid(beats: np.ndarray, beats_per_bar: int = 4, first_downbeat: int = 0) -> BarGrid:
    """A checked BarGrid; AudioError when it holds no complete bar."""
    beats = np.asarray(beats, dtype=float)
    if beats_per_bar < 1:
        raise AudioError(f"beats per bar must be at least 1, not {beats_per_bar}")
    if not 0 <= first_downbeat < max(len(beats), 1):
        raise AudioError(f"first downbeat {first_downbeat} is not one of the {len(beats)} beats")
    grid = BarGrid(beats, int(beats_per_bar), int(first_downbeat))
    if grid.n_bars < 1:
        raise AudioError(f"{len(beats)} beats make no complete bar of {beats_per_bar} beats")
    return grid


def grid_from_tempo(bpm: float, duration: float, beats_per_bar: int = 4, first_beat: float = 0.0) -> BarGrid:
    """A steady grid at ``bpm`` from ``first_beat`` seconds up to ``duration``."""
    if not bpm > 0:
        raise AudioError(f"tempo {bpm} bpm is not positive")
    # a millisecond of slack: a BVH frame time of 0.0333333 s makes 240 frames 7.9999992 s, not 8
    beats = np.arange(first_beat, duration + 1e-3, 60.0 / bpm)
    return make_grid(beats, beats_per_bar, 0)


def strongest_phase(accent: np.ndarray, beats_per_bar: int) -> int:
    """The beat phase (0 .. beats_per_bar-1) whose beats carry the most accent on average.

    ``accent`` [N] is a per-beat strength, e.g. the low-frequency onset energy at
    each beat: bass drums and bass notes mostly fall on downbeats.
    """
    n = len(accent)
    scores = [accent[p:n:beats_per_bar].mean() if p < n else -np.inf for p in range(beats_per_bar)]
    return int(np.argmax(scores))


def nearest_beat(beats: np.ndarray, time: float) -> int:
    return int(np.argmin(np.abs(np.asarray(beats) - time)))
