"""The studio's first launch on a fresh install, printed as JSON.

    python benchmarks/bench_launch.py [--cold]

On an empty cache: the set-up step (``choreo demo --prepare``, which scripts/setup.sh
runs before opening the studio) and then the launch, from starting the process to the
demo ready to play; a second launch; with ``--cold``, also a launch on an empty cache
without the set-up step (what a first launch cost before). Needs a display (Xvfb is
started when there is none).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child() -> None:
    """In the launched process: open the studio on the demo, print the seconds until it is ready."""
    sys.path.insert(0, str(ROOT))
    from PySide6.QtGui import QSurfaceFormat
    from PySide6.QtWidgets import QApplication
    from app.main import gl_format, make_project
    QSurfaceFormat.setDefaultFormat(gl_format())
    app = QApplication([])
    from app.window import MainWindow
    window = MainWindow(make_project(None))
    window.show()
    while not window.ready:
        app.processEvents()
        time.sleep(0.005)
    print("READY", flush=True)
    window.close()


def launch(env: dict) -> float:
    """Seconds from starting a studio process to the demo ready to play."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, __file__, "--child"], env=env, stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.startswith("READY"):
            elapsed = time.perf_counter() - start
            break
    else:
        raise RuntimeError("the studio did not get ready")
    proc.wait()
    return round(elapsed, 2)


def main(cold: bool) -> dict:
    xvfb = None
    env = dict(os.environ)
    if not env.get("DISPLAY"):
        xvfb = subprocess.Popen(["Xvfb", ":97", "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                                stderr=subprocess.DEVNULL)
        env["DISPLAY"] = ":97"
        time.sleep(1.0)
    out = {}
    try:
        if cold:
            with tempfile.TemporaryDirectory() as cache:
                out["first_launch_without_setup_s"] = launch(dict(env, CHOREO_CACHE=cache))
        with tempfile.TemporaryDirectory() as cache:
            env["CHOREO_CACHE"] = cache
            start = time.perf_counter()
            subprocess.run([str(Path(sys.executable).with_name("choreo")), "demo", "--prepare"], env=env,
                           check=True, capture_output=True)
            out["setup_prepare_s"] = round(time.perf_counter() - start, 2)
            out["first_launch_s"] = launch(env)
            out["second_launch_s"] = launch(env)
    finally:
        if xvfb is not None:
            xvfb.terminate()
    return out


if __name__ == "__main__":
    if "--child" in sys.argv:
        child()
    else:
        print(json.dumps(main("--cold" in sys.argv), indent=2))
