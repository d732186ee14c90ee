"""Every generation method: generate time, peak memory, quality, and style fidelity; printed as JSON.

    python benchmarks/bench_methods.py [--quick]

1. Generate time and peak traced memory (tracemalloc, which numpy reports to) of
   each method on a 90-bar song with a library of about 2,000 segments (the
   demo library's dances, mirrored, repeated under new names), cold (first call,
   derived data included) and warm (a second call after one pin change).
2. The quality report of each method's dance of the demo song.
3. Style fidelity, leave-one-out: for every dance of the two-style material
   (``resources/styles.py``: rock and waltz), its own music is the song and the
   library is every other dance; the figure is the fraction of the danced time
   whose source dance has the song's style (1.0 = always the right style).
"""
from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.library import Library, Segment, SegmentFeatures, build_library, load_library  # noqa: E402
from core.methods import METHODS  # noqa: E402
from core.project import Project  # noqa: E402
from core.quality import evaluate  # noqa: E402


def repeated_library(lib: Library, copies: int) -> Library:
    """``lib`` with every dance repeated ``copies`` times under new names (segments and features too)."""
    dances, segments = [], []
    for c in range(copies):
        for d in lib.dances:
            dances.append(replace(d, name=f"{d.name}_c{c}"))
        base = c * len(lib.dances)
        segments += [Segment(f"{lib.dances[s.dance].name}_c{c}:{s.bar}{'m' if lib.dances[s.dance].mirrored else ''}",
                             s.dance + base, s.bar, s.start, s.stop, s.duration) for s in lib.segments]
    f = lib.features
    arrays = {k: np.concatenate([v] * copies) for k, v in f.__dict__.items() if isinstance(v, np.ndarray)}
    return Library(lib.skeleton, lib.roles, lib.fps, dances, segments, SegmentFeatures(sim_scale=f.sim_scale, **arrays),
                   lib.source)


def long_song(folder: Path, bars: int) -> Path:
    import soundfile as sf
    from resources.demo import SR, synth_music
    energy = np.repeat(np.random.default_rng(5).choice([0.25, 0.5, 0.8, 1.0], size=bars // 4 + 1), 4)[:bars]
    path = folder / f"song_{bars}.wav"
    sf.write(str(path), synth_music(118.0, energy, seed=4242), SR)
    return path


def timed_generate(project: Project) -> tuple[float, float, object]:
    """Seconds of one generate, then the peak traced memory of another (tracemalloc slows Python-heavy
    code several times, so it never runs while the clock does)."""
    t = time.perf_counter()
    plan = project.method_object().generate(project.request())
    seconds = time.perf_counter() - t
    tracemalloc.start()
    project.method_object().generate(project.request())
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return seconds, peak / 2 ** 20, plan


def method_timings(tmp: Path, lib: Library, bars: int) -> dict:
    song = long_song(tmp, bars)
    out = {}
    for name in METHODS:
        p = Project(song_path=str(song), method=name)
        p.library = lib
        p.song  # the song analysis is shared by every method, not timed
        cold, peak, plan = timed_generate(p)
        p.pins = {bars // 2: lib.segments[11].id}
        warm, _, _ = timed_generate(p)
        out[name] = {"segments": len(lib), "bars": p.song.n_bars, "placements": len(plan.placements),
                     "cold_s": round(cold, 3), "after_pin_change_s": round(warm, 3), "peak_traced_mb": round(peak, 1)}
    return out


def quality_by_method(demo: Library) -> dict:
    from resources.demo import demo_song
    out = {}
    for name in METHODS:
        p = Project(song_path=str(demo_song()), method=name)
        p.library = demo
        p.generate()
        motion, seams = p.dance()
        out[name] = {k: (round(v, 4) if isinstance(v, float) else v)
                     for k, v in evaluate(motion, demo.roles, p.song.grid.beats, seams).items()}
    return out


def style_fidelity(tmp: Path) -> dict:
    from resources.styles import write_style_library
    folder = write_style_library(tmp / "styles")
    rows, per_style = [], {}
    for held in sorted(folder.glob("*.bvh")):
        rest = tmp / f"without_{held.stem}"
        rest.mkdir()
        for f in folder.iterdir():
            if f.stem != held.stem:
                shutil.copy(f, rest / f.name)
        meta = json.loads(held.with_suffix(".json").read_text())
        style = meta["tags"]["style"]
        lib = build_library(rest)
        for unit in ("novelty", "bar"):
            p = Project(song_path=str(held.with_suffix(".wav")), beats_per_bar=meta["beats_per_bar"],
                        method="similarity", method_parameters={"similarity": {"unit": unit}})
            p.library = lib
            plan = p.generate()
            right = sum(q.duration for q in plan.placements
                        if lib.dances[lib.dance_index(q.dance, q.mirrored)].tags["style"] == style)
            fraction = right / sum(q.duration for q in plan.placements)
            rows.append({"song": held.stem, "style": style, "unit": unit, "right_style_fraction": round(fraction, 3)})
            per_style.setdefault(f"{style}/{unit}", []).append(fraction)
    return {"per_song": rows, "mean": {k: round(float(np.mean(v)), 3) for k, v in per_style.items()}}


def main() -> None:
    quick = "--quick" in sys.argv
    from core import kernels
    from resources.demo import demo_library_path
    kernels.wait_until_loaded()  # as the studio loads it once it is up
    demo = load_library(demo_library_path())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        copies = 2 if quick else int(np.ceil(2000 / len(demo)))
        report = {"generate": method_timings(tmp, repeated_library(demo, copies), 30 if quick else 90),
                  "quality_on_demo_song": quality_by_method(demo),
                  "style_fidelity_leave_one_out": style_fidelity(tmp)}
    import resource
    report["process_peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
