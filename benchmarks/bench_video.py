"""Video export speed at 1280x720, printed as JSON: frames per second against real time.

    python benchmarks/bench_video.py [SECONDS]
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.export.video import export_video, frame_count  # noqa: E402
from core.library import load_library  # noqa: E402
from resources.demo import demo_library_path, demo_song  # noqa: E402


def main(seconds: float = 10.0) -> dict:
    lib = load_library(demo_library_path())
    motion = lib.dances[0].motion
    motion = motion.frames(0, int(seconds * motion.fps))
    fps = 30.0
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        export_video(motion, Path(tmp) / "bench.mp4", demo_song(), (1280, 720), fps)
        elapsed = time.perf_counter() - t
    n = frame_count(motion.duration, fps)
    return {"size": "1280x720", "frames": n, "seconds": round(elapsed, 3), "export_fps": round(n / elapsed, 2),
            "real_time_factor": round(n / fps / elapsed, 3)}


if __name__ == "__main__":
    print(json.dumps(main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0), indent=2))
