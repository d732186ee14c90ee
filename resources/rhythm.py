"""Songs rendered from a score, with the beats and downbeats the score puts them on.

Test material for beat, tempo and meter tracking: each style is a small
arrangement (drums, bass, chords) written in beats, rendered by a numpy
synthesiser onto a beat clock that can drift (a slow tempo wave) and be played
loosely (per-note timing jitter), the way people play. The answer is known by
construction: ``RenderedSong.beats`` are the clock's beats, not a detector's.

Rendered songs are easier than studio recordings (no reverb, no vocals, clean
drums); they show that tracking works across tempi and meters, not how well it
does on real records.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SR = 22050
STYLES = ("click", "rock", "waltz", "ballad", "funk", "metal")


@dataclass(frozen=True)
class RenderedSong:
    """samples [n] float32 at ``SR``; beats [N] and downbeats [K] in seconds."""

    samples: np.ndarray
    beats: np.ndarray
    downbeats: np.ndarray
    bpm: float
    beats_per_bar: int
    style: str

    @property
    def name(self) -> str:
        return f"{self.style}-{self.beats_per_bar}-{self.bpm:g}"


def beat_clock(bpm: float, n_beats: int, drift: float, rng: np.random.Generator) -> np.ndarray:
    """Times [n_beats + 1] s of beats whose tempo follows a slow wave of relative depth ``drift``."""
    phase = rng.uniform(0, 2 * np.pi)
    k = np.arange(n_beats)
    # one tempo cycle every 32 beats: a musician's push and pull, not a tempo change
    tempo = bpm * (1 + drift * np.sin(2 * np.pi * k / 32 + phase))
    return np.concatenate([[0.0], np.cumsum(60.0 / tempo)])


def _drums(rng: np.random.Generator, sr: int) -> dict[str, np.ndarray]:
    t = np.arange(int(0.3 * sr)) / sr
    noise = rng.standard_normal(len(t))
    return {
        "kick": np.sin(2 * np.pi * (48 + 100 * np.exp(-t * 35)) * t) * np.exp(-t * 14),
        "snare": 0.6 * noise * np.exp(-t * 22) + 0.4 * np.sin(2 * np.pi * 190 * t) * np.exp(-t * 30),
        "hat": np.diff(noise * np.exp(-t * 90), prepend=0.0),
        "crash": np.diff(noise * np.exp(-t * 6), prepend=0.0),
        "click": np.sin(2 * np.pi * 1000 * t) * np.exp(-t * 60),
    }


def _tone(freq: float, seconds: float, decay: float, sr: int, partials: int = 4) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    return sum(np.sin(2 * np.pi * k * freq * t) / k ** 1.3 for k in range(1, partials + 1)) * np.exp(-t * decay)


# each pattern: (instrument, position in beats within the bar, gain); bar-level tonal parts follow
def _pattern(style: str, m: int) -> list[tuple[str, float, float]]:
    beats = range(m)
    if style == "click":
        return [("click", b, 1.0 if b == 0 else 0.4) for b in beats]
    if style == "rock":
        back = (1, 3) if m == 4 else (1, 2)
        return ([("kick", 0, 1.0)] + ([("kick", 2, 0.8), ("kick", 2.5, 0.5)] if m == 4 else [])
                + [("snare", b, 0.8) for b in back] + [("hat", b / 2, 0.25) for b in range(2 * m)])
    if style == "waltz":
        return [("bass", 0, 1.0)] + [("chord", b, 0.55) for b in range(1, m)]
    if style == "ballad":
        return ([("kick", 0, 0.6), ("bass", 0, 0.8), ("pad", 0, 0.7)] + [("snare", m // 2 + (m % 2), 0.3)]
                + [("arp", b / 2, 0.3) for b in range(2 * m)])
    if style == "funk":
        return ([("kick", 0, 1.0), ("kick", 1.5, 0.7)] + ([("kick", 2.75, 0.6)] if m == 4 else [])
                + [("snare", b, 0.8) for b in range(1, m, 2)] + [("hat", b / 4, 0.15 + 0.1 * (b % 2 == 0))
                                                              for b in range(4 * m)]
                + [("bass", 0, 0.8), ("bass", 1.5, 0.6), ("chord", 0.5, 0.4)])
    if style == "metal":
        return ([("crash", 0, 0.5)] + [("kick", b / 2, 0.7) for b in range(2 * m)]
                + [("snare", b, 0.9) for b in range(1, m, 2)] + [("chord", b, 0.5) for b in beats])
    raise ValueError(f"unknown style {style!r}; one of {', '.join(STYLES)}")


def render_song(style: str, bpm: float, beats_per_bar: int = 4, n_bars: int = 12, seed: int = 0,
                drift: float = 0.0, jitter: float = 0.0, sr: int = SR) -> RenderedSong:
    """Render ``n_bars`` of ``style`` at ``bpm`` in ``beats_per_bar``.

    drift : relative depth of the tempo wave (0.03 is a loose band)
    jitter : standard deviation in seconds of each note's timing error
    """
    rng = np.random.default_rng(seed)
    n_beats = n_bars * beats_per_bar
    clock = beat_clock(bpm, n_beats, drift, rng)
    beat = 60.0 / bpm
    drums = _drums(rng, sr)
    progression = rng.choice([0, 5, 7, 9, 3, 10], size=n_bars)
    n = int((clock[-1] + 1.0) * sr)
    y = np.zeros(n)
    for bar in range(n_bars):
        root = 110.0 * 2 ** (progression[bar] / 12)
        for inst, pos, gain in _pattern(style, beats_per_bar):
            b = bar * beats_per_bar + pos
            t = np.interp(b, np.arange(len(clock)), clock) + jitter * rng.standard_normal()
            if inst in drums:
                sound = drums[inst]
            elif inst == "bass":
                sound = _tone(root / 2, 1.5 * beat, 4.0, sr)
            elif inst == "pad":
                sound = sum(_tone(root * r, beats_per_bar * beat, 0.8, sr, 3) for r in (1, 1.26, 1.5)) / 3
            elif inst == "arp":
                sound = _tone(root * (1, 1.26, 1.5, 2)[int(2 * pos) % 4] * 2, 0.5 * beat, 6.0, sr)
            else:  # chord
                sound = sum(_tone(root * r, beat, 5.0, sr) for r in (1, 1.26, 1.5)) / 3
            start = max(int(t * sr), 0)
            m = min(len(sound), n - start)
            y[start:start + m] += gain * sound[:m]
    y += 0.003 * rng.standard_normal(n)
    beats = clock[:-1]
    return RenderedSong((0.8 * y / np.abs(y).max()).astype(np.float32), beats, beats[::beats_per_bar],
                        float(bpm), beats_per_bar, style)


def song_set(seed: int = 0, n_bars: int = 24) -> list[RenderedSong]:
    """The benchmark's set: every style over 70-180 bpm, in 3/4 and 4/4, played loosely."""
    plan = [("click", 70, 4), ("click", 180, 3), ("rock", 96, 4), ("rock", 132, 4), ("rock", 170, 4),
            ("rock", 150, 3), ("waltz", 84, 3), ("waltz", 180, 3), ("waltz", 110, 4), ("ballad", 72, 4),
            ("ballad", 76, 3), ("funk", 104, 4), ("funk", 118, 3), ("metal", 176, 4), ("metal", 140, 3)]
    return [render_song(style, bpm, m, n_bars, seed + i, drift=0.02, jitter=0.008)
            for i, (style, bpm, m) in enumerate(plan)]
