"""The low-level synchroniser: dance words placed on the song's beats and joined.

Each word with an emphasis is played at the stretch that makes it span its beats at
the song's tempo and placed so that its emphasis frame, T(1/2), falls on the beat after
the previous word's emphasis (a connection word starts where the previous word ends).
Its time warp has knots at its first frame, its emphasis and its end, so the emphasis
lands on the beat exactly. With the previous word:

- where the previous word's retraction overlaps this one's preparation, both are cut
  at the middle of the overlap, and over the overlap (at most MAX_BLEND each side) the
  previous word's retraction is cross-faded into this one's preparation by SLERP of the
  joint rotations (a ``"slerp"`` join of ``core.stitch``);
- where the overlap would reach this word's emphasis, this word is dropped (the next
  beat gets another);
- where they do not meet, the gap is a SLERP from the previous word's last frame to this
  one's first (a ``"slerp-hold"`` join).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_BLEND = 0.3  # s: an overlap's cross-fade on each side of the cut at most
HOLD = 1e-4  # s of source a held last frame advances over a gap (warp knots must increase)


@dataclass
class TimedWord:
    """A word on the song's timeline: song seconds ``target`` [k] mapped to its source seconds
    ``source`` [k] (knots of a piecewise-linear warp: start, emphasis when it has one, end)."""

    word: int
    target: list[float]
    source: list[float]
    emphasis: float | None  # song time of the emphasis
    blend_in: float = 0.0
    blend_out: float = 0.0
    join: str = "inertialise"  # "slerp" or "slerp-hold" once joined to the word before (core.stitch)

    @property
    def start(self) -> float:
        return self.target[0]

    @property
    def end(self) -> float:
        return self.target[-1]

    def source_at(self, t: float) -> float:
        return float(np.interp(t, self.target, self.source))

    def trim_end(self, t: float) -> None:
        """End at song time ``t`` (inside the word): later knots go."""
        s = self.source_at(t)
        keep = [i for i, x in enumerate(self.target) if x < t - 1e-9]
        self.target, self.source = [self.target[i] for i in keep] + [t], [self.source[i] for i in keep] + [s]

    def trim_start(self, t: float) -> None:
        s = self.source_at(t)
        keep = [i for i, x in enumerate(self.target) if x > t + 1e-9]
        self.target, self.source = [t] + [self.target[i] for i in keep], [s] + [self.source[i] for i in keep]

    def move_end(self, t: float) -> None:
        """End at ``t`` later than now: the last stretch (the retraction) is slowed to reach it."""
        self.target[-1] = t

    def move_start(self, t: float) -> None:
        self.target[0] = t


def timed_word(word: int, source_start: float, source_end: float, source_emphasis: float | None,
               stretch: float, beat: float | None, start: float | None = None) -> TimedWord:
    """A word of source seconds [source_start, source_end) played ``stretch`` times slower, its
    emphasis at song time ``beat`` (or, for a connection, starting at ``start``)."""
    if source_emphasis is None:
        return TimedWord(word, [start, start + (source_end - source_start) * stretch], [source_start, source_end],
                         None)
    return TimedWord(word, [beat - (source_emphasis - source_start) * stretch, beat,
                            beat + (source_end - source_emphasis) * stretch],
                     [source_start, source_emphasis, source_end], beat)


def join(previous: TimedWord, current: TimedWord) -> bool:
    """Fit ``current`` after ``previous`` (see the module docstring); False when it is dropped."""
    if current.emphasis is not None and previous.end >= current.emphasis:
        return False
    if current.start < previous.end:  # overlap: cut in its middle, between the two emphases
        low = previous.emphasis if previous.emphasis is not None else previous.start
        high = current.emphasis if current.emphasis is not None else current.end
        cut = float(np.clip((current.start + previous.end) / 2, low + 1e-3, high - 1e-3))
        half_before, half_after = cut - current.start, previous.end - cut
        previous.trim_end(cut)
        current.trim_start(cut)
        previous.blend_out, current.blend_in = min(half_before, MAX_BLEND), min(half_after, MAX_BLEND)
        current.join = "slerp"
    elif current.start > previous.end + 1e-6:  # a gap: hold the last frame, SLERP to the next first
        gap = current.start - previous.end
        previous.target.append(current.start)
        previous.source.append(previous.source[-1] + HOLD)
        previous.blend_out = gap
        current.join = "slerp-hold"
    return True

