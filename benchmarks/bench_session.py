"""A long editing session on the Project document: memory at the start and the end, printed as JSON.

    python benchmarks/bench_session.py [--cycles N] [--stitch] [--idle] [--dances N]

Each cycle is what a user does to one bar: a feedback round, a like, Set (a pin),
Generate (once every segment has been shown for a bar, its rounds come back empty and
the like and pin go to the bar's current segment). The undo history keeps its last 500 steps and the fill its last 64
solved runs, so memory must level off instead of growing with the cycles. With ``--stitch`` each
cycle also stitches the dance, as the studio does before the viewport shows it, and the mean
milliseconds of each stage (search, pin + generate, stitch with the joint positions the viewport
draws) are printed, and the mean and 95th percentile of pin to picture (pin + generate + stitch, what
the studio's worker does between Set and the viewport's new dance); memory is then not traced
(tracing slows every allocation). ``--idle`` gives each cycle the studio's idle work after its
generate (``Method.prepare_edits``, which the studio runs while the user looks), timed apart.
``--dances N`` uses a library of N demo-style dances (22 bars each) instead of the demo's.
"""
from __future__ import annotations

import json
import sys
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from core.library import load_library  # noqa: E402
from core.project import Project, set_pin, toggle_like  # noqa: E402


def main() -> None:
    cycles = int(sys.argv[sys.argv.index("--cycles") + 1]) if "--cycles" in sys.argv else 10_000
    from core import kernels
    from resources.demo import demo_library_path, demo_song
    kernels.wait_until_loaded()  # as the studio loads it once it is up
    p = Project(song_path=str(demo_song()))
    if "--dances" in sys.argv:
        p.library = dance_library(int(sys.argv[sys.argv.index("--dances") + 1]))
    else:
        p.library = load_library(demo_library_path())
    p.generate()
    stitch = "--stitch" in sys.argv
    if not stitch:
        tracemalloc.start()
    marks = {}
    idle = "--idle" in sys.argv
    stages = {"search": 0.0, "pin_and_generate": 0.0, "stitch": 0.0, **({"idle": 0.0} if idle else {})}
    pictures = []
    t0 = time.perf_counter()
    for i in range(cycles):
        q = i % p.song.n_bars
        t = time.perf_counter()
        shown = p.search(q).candidates  # empty once every segment has been shown for the bar
        stages["search"] += time.perf_counter() - t
        seg = p.library.segments[shown[0]].id if shown else p.bar_placement(q).segment
        p.history.push(toggle_like(p, q, seg))
        t = time.perf_counter()
        p.history.push(set_pin(p, q, seg))
        p.generate()
        stages["pin_and_generate"] += time.perf_counter() - t
        if stitch:
            s0 = time.perf_counter()
            p.stitched()
            stages["stitch"] += time.perf_counter() - s0
            pictures.append(time.perf_counter() - t)
        if idle:
            t = time.perf_counter()
            p.method_object().prepare_edits(p.request())
            stages["idle"] += time.perf_counter() - t
        if not stitch and i in (99, cycles // 2, cycles - 1):
            marks[i + 1] = round(tracemalloc.get_traced_memory()[0] / 2 ** 20, 2)
    peak = tracemalloc.get_traced_memory()[1] if not stitch else 0
    print(json.dumps({"cycles": cycles, "seconds": round(time.perf_counter() - t0, 1),
                      "traced_mb_after_cycles": marks, "peak_traced_mb": round(peak / 2 ** 20, 2),
                      "undo_steps_kept": len(p.history.done), "fill_runs_cached": len(p.method_object()._filler._runs),
                      "mean_ms_per_cycle": {k: round(1000 * v / cycles, 1) for k, v in stages.items() if stitch or k != "stitch"},
                      **({"pin_to_picture_ms": {"mean": round(1000 * float(np.mean(pictures)), 1),
                                                "p95": round(1000 * float(np.percentile(pictures, 95)), 1)}}
                         if stitch else {}),
                      "bars": p.song.n_bars, "segments": len(p.library)},
                     indent=2))


def dance_library(n: int):
    """A library of ``n`` demo-style dances (built once, then from the cache)."""
    import tempfile
    from core.library import build_library
    from resources.demo import DANCE_TEMPI, write_dances
    folder = Path(tempfile.gettempdir()) / f"choreo-bench-{n}-dances"
    if not folder.is_dir():
        write_dances(folder, [DANCE_TEMPI[i % len(DANCE_TEMPI)] + 2 * (i // len(DANCE_TEMPI)) for i in range(n)],
                     music=False)
    return build_library(folder)


if __name__ == "__main__":
    main()
