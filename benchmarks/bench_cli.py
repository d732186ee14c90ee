"""``choreo generate`` end to end on a large library, printed as JSON.

    python benchmarks/bench_cli.py [--dances N] [--bars K] [--runs R]

A library of N demo-style dances (default 910, 22 bars each: about 20,000 segments) and a
song of K bars (default 90) are made once in the temporary folder. The first run of
``choreo generate`` builds what the cache keeps (the library, its transition graph, the
song's analysis); each later run is what a user waits for with all of that cached: a new
process that opens the library, fills the song, stitches the dance, writes the BVH and
prints its quality report. Printed: the seconds of the first run and of each later one, and
the largest peak resident memory of any run. Then, in this process, the hardest fill for that
library: K bars of equal length with random climax levels (every bar fitted by every segment,
the music cost no help in telling near-duplicate moves apart), and a re-fill after one pin:
as ``choreo generate`` runs it (numpy), then with the compiled loops loaded, as the studio runs it.
Before and after, the machine's pace (``bench_engine.machine_pace_ms``), and the share of CPU
time the host took meanwhile (``bench_engine.stolen_share``).
"""
from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def song(bars: int) -> Path:
    """A demo-style song of ``bars`` bars at 118 bpm (quiet and loud sections), made once."""
    import soundfile as sf
    from resources.demo import SR, synth_music
    path = Path(tempfile.gettempdir()) / f"choreo-bench-song-{bars}-bars.wav"
    if not path.is_file():
        energy = np.tile([0.2, 0.5, 1.0, 0.3, 1.0, 0.6], bars // 6 + 1)[:bars]
        sf.write(str(path), synth_music(118.0, energy, seed=bars), SR)
    return path


def hardest_fill(folder: Path, bars: int) -> dict:
    """Seconds and exact joins of the fill with random climax levels and equal bars, and of the
    re-fill after pinning bar 10 to the segment the fill put on bar 11."""
    from core.fill import Filler
    from core.library import open_library
    from core.transitions import library_graph
    lib = open_library(folder)
    climax = np.random.default_rng(0).random(bars)
    filler = Filler(lib, climax, np.full(bars, float(np.median(lib.features.duration))), graph=library_graph(lib))
    t0 = time.perf_counter()
    plan = filler.solve({})
    fill_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    again = filler.solve({10: int(plan.segments[11])})
    return {"fill_s": round(fill_s, 2), "refill_s": round(time.perf_counter() - t0, 2),
            "exact_joins": filler.relaxer.exact_pairs + filler.reverse_relaxer().exact_pairs,
            "bars_mended_past_the_search_budget": [plan.mended, again.mended]}


def compiled_hardest_fill(folder: Path, bars: int) -> dict:
    """``hardest_fill`` with the layer steps' compiled loops loaded (``core.kernels``)."""
    from core import kernels
    return hardest_fill(folder, bars) if kernels.wait_until_loaded() else {}


def main() -> None:
    argv = sys.argv[1:]
    get = lambda flag, default: int(argv[argv.index(flag) + 1]) if flag in argv else default
    n_dances, bars, runs = get("--dances", 910), get("--bars", 90), get("--runs", 3)
    from bench_engine import cpu_counters, machine_pace_ms, stolen_share
    from bench_session import dance_library
    pace, counters = machine_pace_ms(), cpu_counters()
    t0 = time.perf_counter()
    lib = dance_library(n_dances)  # written once, imported on every core
    made = {"library_s": round(time.perf_counter() - t0, 1), "segments": len(lib)}
    folder, wav = Path(lib.source), song(bars)
    out = Path(tempfile.mkdtemp(prefix="choreo-bench-cli-")) / "dance.bvh"
    command = [sys.executable, "-m", "core.cli", "generate", str(wav), "--library", str(folder), "--out", str(out)]
    seconds = []
    for _ in range(runs + 1):
        t0 = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
        seconds.append(round(time.perf_counter() - t0, 2))
        if done.returncode != 0:
            raise SystemExit(done.stderr)
    print(json.dumps({"machine_pace_ms_before": pace, **made, "song_bars": bars, "first_run_s": seconds[0],
                      "cached_runs_s": seconds[1:],
                      "peak_rss_mb_of_any_run": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1),
                      "last_output": done.stdout.strip().splitlines()[0],
                      "hardest_fill": hardest_fill(folder, bars),
                      "hardest_fill_with_compiled_loops": compiled_hardest_fill(folder, bars),
                      "machine_pace_ms_after": machine_pace_ms(),
                      "cpu_time_stolen_by_the_host": stolen_share(counters, cpu_counters())}, indent=2))


if __name__ == "__main__":
    main()
