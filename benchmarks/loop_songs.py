"""Real recordings with known beats: Sonic Pi's drum and percussion loops, repeated into songs.

    apt-get install sonic-pi-samples      # the loops, CC0 and CC-BY (see its copyright file)
    python benchmarks/loop_songs.py OUT   # then: python benchmarks/bench_beats.py --folder OUT

Each loop is a recorded performance cut to a whole number of beats: of the
power-of-two beat counts (1 .. 32) exactly one gives a tempo in 85-170 bpm for
every loop used here, and the loop is taken to start on a downbeat. A loop is
repeated to at least 40 s and written with a ``.beats`` file (time, position in a
4/4 bar). The tempo is certain (the loop's length); the phase is an assumption
that a loop beginning with a rest breaks (mika's first hit is an eighth in), so
read F and CMLt of such a loop with care and trust the tempo columns. (Taking the
first onset as the first beat instead fixes mika and breaks four others, whose
first hit is a pickup.)
The drone loop, which has no beat, is left out. These are real sounds but
perfectly steady tempi: easier than a band's recording in that one respect.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import soundfile as sf

SAMPLES = Path("/usr/share/sonic-pi/samples")
SONG_SECONDS = 40.0
BEATS_PER_BAR = 4


def loop_beats(duration: float) -> int:
    """The power-of-two beat count that puts a loop of ``duration`` s in 85-170 bpm."""
    counts = [n for n in (1, 2, 4, 8, 16, 32) if 85 <= 60 * n / duration <= 170]
    if len(counts) != 1:
        raise ValueError(f"a loop of {duration:.3f} s has no single beat count in 85-170 bpm: {counts}")
    return counts[0]


def write_loop_song(loop: Path, out: Path) -> Path:
    y, sr = sf.read(str(loop), always_2d=True)
    n_beats = loop_beats(len(y) / sr)
    repeats = int(np.ceil(SONG_SECONDS * sr / len(y)))
    song = np.tile(y, (repeats, 1))
    period = len(y) / sr / n_beats
    beats = np.arange(repeats * n_beats) * period
    target = out / f"{loop.stem}.wav"
    sf.write(str(target), song, sr)
    positions = np.arange(len(beats)) % BEATS_PER_BAR + 1
    np.savetxt(target.with_suffix(".beats"), np.column_stack([beats, positions]), fmt=["%.4f", "%d"])
    return target


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    if not SAMPLES.is_dir():
        sys.exit(f"{SAMPLES} is not there: apt-get install sonic-pi-samples")
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for loop in sorted(SAMPLES.glob("loop_*.flac")):
        if "drone" in loop.stem:
            continue
        print(write_loop_song(loop, out))


if __name__ == "__main__":
    main()
