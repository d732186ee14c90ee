"""Test material of two musical styles: dances paired with rock or waltz music, and songs of each.

Rock: drums (kick, snare, hi-hat) and bass in 4/4 at a fast tempo, from the demo's
synthesiser. Waltz: plucked piano-like chords in 3/4 at a slow tempo, a bass
note on each bar's first beat, no drums. Each dance's JSON carries
``{"tags": {"style": ...}}``. Every piece has its own seed, so a song made here
is never the music of a library dance.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .demo import SR, _dance_motion, _sections, synth_music

STYLES = {"rock": (132.0, 138.0, 144.0), "waltz": (80.0, 86.0, 92.0)}
BARS = 14


def waltz_music(bpm: float, n_bars: int, seed: int, sr: int = SR) -> np.ndarray:
    """Plucked chords in 3/4 [n]: a chord tone on every beat, the bass on each bar's first."""
    rng = np.random.default_rng(seed)
    beat = 60.0 / bpm
    n = int(n_bars * 3 * beat * sr)
    y = np.zeros(n)
    t = np.arange(int(1.2 * sr)) / sr
    progression = [0, 5, 7, 0, 9, 5, 7, 0]
    for i in range(n_bars * 3):
        root = 220.0 * 2 ** (progression[(i // 3 + seed) % len(progression)] / 12)
        pos = i % 3
        freq = root * (0.5 if pos == 0 else (1.25, 1.5)[pos - 1] * (1 + 0.002 * rng.standard_normal()))
        tone = sum(np.sin(2 * np.pi * k * freq * t) / k ** 1.5 for k in (1, 2, 3, 4)) * np.exp(-t * 3.5)
        start = int(i * beat * sr)
        m = min(len(t), n - start)
        y[start:start + m] += (1.0 if pos == 0 else 0.6) * tone[:m]
    return (0.7 * y / np.abs(y).max()).astype(np.float32)


def style_music(style: str, bpm: float, n_bars: int, seed: int) -> np.ndarray:
    if style == "waltz":
        return waltz_music(bpm, n_bars, seed)
    return synth_music(bpm, _sections(n_bars, np.random.default_rng(seed)), seed)


def write_style_library(folder: Path) -> Path:
    """A library folder of rock and waltz dances (BVH + WAV + JSON each); returns ``folder``."""
    import soundfile as sf
    from core.motion.bvh import write_bvh
    folder.mkdir(parents=True, exist_ok=True)
    for s, (style, tempi) in enumerate(STYLES.items()):
        for k, bpm in enumerate(tempi):
            seed = 10 * s + k
            rng = np.random.default_rng(seed)
            beats_per_bar = 3 if style == "waltz" else 4
            bars4 = int(np.ceil(BARS * beats_per_bar / 4))  # the motion generator counts bars of 4 beats
            moves = [(int(rng.integers(12)), float(rng.choice([-1.0, 1.0]))) for _ in range(bars4)]
            name = f"{style}_{k}"
            write_bvh(folder / f"{name}.bvh", _dance_motion(bpm, moves, _sections(bars4, rng)))
            sf.write(str(folder / f"{name}.wav"), style_music(style, bpm, BARS, seed), SR)
            (folder / f"{name}.json").write_text(json.dumps({"beats_per_bar": beats_per_bar, "bpm": bpm,
                                                             "tags": {"style": style}}))
    return folder


def write_style_song(path: Path, style: str, bpm: float, n_bars: int = 16, seed: int = 1000) -> Path:
    """A song of ``style`` whose music is in no library dance (its own seed)."""
    import soundfile as sf
    path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(path), style_music(style, bpm, n_bars, seed), SR)
    return path
