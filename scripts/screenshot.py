"""Regenerate docs/screenshot.png: the studio on the built-in demo at 1366 x 740, with a bar
selected, a liked move and a pinned one (run under a display or xvfb-run).

    xvfb-run -a .venv/bin/python scripts/screenshot.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def wait(app, until, seconds: float = 120.0) -> None:
    deadline = time.monotonic() + seconds
    while not until():
        if time.monotonic() > deadline:
            raise RuntimeError("the studio did not get there in time")
        app.processEvents()
        time.sleep(0.01)


def main() -> None:
    from PySide6.QtGui import QSurfaceFormat
    from PySide6.QtWidgets import QApplication
    from app.main import gl_format, make_project
    QSurfaceFormat.setDefaultFormat(gl_format())
    app = QApplication([])
    from app.window import MainWindow
    w = MainWindow(make_project(None))
    w.resize(1366, 740)
    w.show()
    wait(app, lambda: w.ready)
    w.select_bar(3)
    w.toggle_like(w.grid.cells[1].segment_id)
    pinned = w.grid.cells[0].segment_id
    w.set_candidate(pinned)
    w.generate()  # after the idle work it stops, when that is still running
    wait(app, lambda: not w.busy and w.project.bar_placement(3).segment == pinned)
    w.select_bar(3)
    w.seek(float(w.project.song.grid.bars[3, 0]) + 0.4)
    end = time.monotonic() + 1.0
    wait(app, lambda: time.monotonic() > end)
    w.grab().save(str(ROOT / "docs" / "screenshot.png"))
    w.undo.setClean()
    w.close()


if __name__ == "__main__":
    main()
