"""Video export speed at 1280x720, printed as JSON: frames per second against real time.

    python benchmarks/bench_video.py [SECONDS] [--studio]

The engine's export (what ``choreo render`` runs) of a SECONDS-long demo dance; with
``--studio``, also the studio's File > Export video of the demo's whole dance, with the
window open (Xvfb is started when there is no display).
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.export.video import export_video, frame_count  # noqa: E402
from core.library import load_library  # noqa: E402
from resources.demo import demo_library_path, demo_song  # noqa: E402


def figures(n: int, fps: float, elapsed: float) -> dict:
    return {"size": "1280x720", "frames": n, "seconds": round(elapsed, 3), "export_fps": round(n / elapsed, 2),
            "real_time_factor": round(n / fps / elapsed, 3)}


def engine(seconds: float) -> dict:
    lib = load_library(demo_library_path())
    motion = lib.dances[0].motion
    motion = motion.frames(0, int(seconds * motion.fps))
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        export_video(motion, Path(tmp) / "bench.mp4", demo_song(), (1280, 720), 30.0)
        elapsed = time.perf_counter() - t
    return figures(frame_count(motion.duration, 30.0), 30.0, elapsed)


def studio() -> dict:
    """The studio's export, timed from the menu action to the file, with the window showing."""
    from PySide6.QtGui import QSurfaceFormat
    from PySide6.QtWidgets import QApplication
    from app.main import gl_format, make_project
    QSurfaceFormat.setDefaultFormat(gl_format())
    app = QApplication.instance() or QApplication([])
    from app.window import MainWindow
    window = MainWindow(make_project(None))
    window.show()
    while not window.ready:
        app.processEvents()
    window.select_bar(1)  # the candidate previews are showing, as they would be
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "studio.mp4"
        t = time.perf_counter()
        window.export_video(str(out))
        while not out.exists():
            app.processEvents()
            time.sleep(0.005)
        elapsed = time.perf_counter() - t
    duration = window.project.dance()[0].duration
    window.close()
    return figures(frame_count(duration, 30.0), 30.0, elapsed)


if __name__ == "__main__":
    if "--studio" in sys.argv and not os.environ.get("DISPLAY"):  # the window needs an X server
        os.execvp("xvfb-run", ["xvfb-run", "-a", sys.executable, *sys.argv])
    numbers = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = {"engine": engine(float(numbers[0]) if numbers else 10.0)}
    if "--studio" in sys.argv:
        out["studio"] = studio()
    print(json.dumps(out, indent=2))
