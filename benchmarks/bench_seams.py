"""Every method's seams, joint steps and feet, on the demo and on real captures; printed as JSON.

    python benchmarks/bench_seams.py [BVH_FOLDER]

For the built-in demo library and for a library of real captures (default: the Perfume
captures of ``../shared/data/bvh/perfume``, linked into a temporary folder with a 128 bpm
click track as each dance's music), every method dances a 124 bpm click-track song (the demo
song for the demo library) with two pins. Per method, with the foot clean-up on and off: the
seam step ratio (the largest joint step within a join window of a seam over the sources' own
largest, ``core.quality.seam_step_ratio``; target at most 1.1), the whole dance's largest step
ratio (each joint's largest step between seams over its own largest in the source frames as
placed; target at most 1.1) and its key joints' 99th-percentile acceleration ratio (target at
most 1.2), the worst moment, and the foot skating (target: at most the library's own dances').
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import soundfile as sf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("CHOREO_CACHE", tempfile.mkdtemp(prefix="bench-seams-"))

from core.library import build_library, load_library  # noqa: E402
from core.methods import METHODS  # noqa: E402
from core.project import Project  # noqa: E402
from core.quality import dance_report  # noqa: E402
from core.stitch import assemble  # noqa: E402
from resources.demo import demo_library_path, demo_song  # noqa: E402

SR = 22050
QUICK = {"two-level": {"epochs": 10, "autoencoder_epochs": 40}}


def click_track(bpm: float, seconds: float) -> np.ndarray:
    """Kicks on every beat, the bar's first beat louder (4/4)."""
    y = np.zeros(int(seconds * SR))
    t = np.arange(int(0.12 * SR)) / SR
    kick = np.sin(2 * np.pi * (60 + 80 * np.exp(-t * 40)) * t) * np.exp(-t * 30)
    for i, b in enumerate(np.arange(0.0, seconds - 0.2, 60.0 / bpm)):
        y[int(b * SR):int(b * SR) + len(kick)] += kick * (1.0 if i % 4 == 0 else 0.35)
    return (0.8 * y / np.abs(y).max()).astype(np.float32)


def capture_library(folder: Path):
    work = Path(tempfile.mkdtemp(prefix="bench-seams-library-"))
    for bvh in sorted(folder.glob("*.bvh")):
        (work / bvh.name).symlink_to(bvh.resolve())
        sf.write(str(work / f"{bvh.stem}.wav"), click_track(128.0, 60.0), SR)
    return build_library(work)


def figures(lib, song: str) -> dict:
    out = {}
    for name, cls in METHODS.items():
        if cls.unavailable():
            out[name] = {"unavailable": cls.unavailable()}
            continue
        p = Project(song_path=song, method=name, method_parameters={name: dict(QUICK.get(name, {}))})
        p.library = lib
        p.pins = {3: lib.segments[5].id, 8: lib.segments[min(30, len(lib) - 1)].id}
        try:
            plan = p.generate()
        except Exception as exc:  # a refusal (e.g. no music for similarity) is a figure too
            out[name] = {"error": str(exc)}
            continue
        row = {}
        for feet in (True, False):
            motion, seams = assemble(lib, plan, feet=feet)
            report = dance_report(lib, plan, motion, seams, p.song.grid.beats, p.song.features.duration)
            worst = report["worst_moments"][0] if report["worst_moments"] else {}
            row["clean-up on" if feet else "clean-up off"] = {
                "seam_step_ratio": round(report["seam_step_ratio"], 3),
                "largest_step_ratio": round(report["largest_step_ratio"], 3),
                "acceleration_p99_ratio": round(report["acceleration_p99_ratio"], 3),
                "worst": f"{worst.get('time', 0):.2f} s {worst.get('joint', '')}",
                "foot_skating": round(report["foot_skating"], 4)}
        row["foot_skating_library"] = round(report["foot_skating_library"], 4)
        out[name] = row
    return out


def main(argv: list[str]) -> dict:
    folder = Path(argv[0]) if argv else Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh" / "perfume"
    song = Path(tempfile.mkdtemp(prefix="bench-seams-song-")) / "click124.wav"
    sf.write(str(song), click_track(124.0, 30.0), SR)
    out = {"demo": figures(load_library(demo_library_path()), str(demo_song()))}
    if folder.is_dir():
        out[str(folder)] = figures(capture_library(folder), str(song))
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:]), indent=2))
