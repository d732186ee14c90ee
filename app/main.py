"""``choreo-studio [SONG | PROJECT.choreo]``: the desktop studio, on the built-in demo by default."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def gl_format():
    from PySide6.QtGui import QSurfaceFormat
    fmt = QSurfaceFormat()
    fmt.setVersion(3, 3)
    fmt.setProfile(QSurfaceFormat.CoreProfile)
    fmt.setDepthBufferSize(24)
    fmt.setSamples(4)
    return fmt


def make_project(path: str | None):
    """The Project for a song or project file, or the demo."""
    from core.project import Project
    if path is None:
        from resources.demo import demo_song
        return Project(song_path=str(demo_song()))
    if path.endswith(".choreo"):
        return Project.load(path)
    if not Path(path).is_file():
        from core.errors import AudioError
        raise AudioError(f"{path}: no such file")
    return Project(song_path=path)


def recover(project, parent):
    """Offer the autosaved copy of ``project`` when one survived a crash."""
    from PySide6.QtWidgets import QMessageBox
    from core.project import Project
    from .window import autosave_path
    saved = autosave_path(project)
    if not saved.is_file():
        return project
    answer = QMessageBox.question(parent, "Choreo Studio",
                                  f"An autosaved copy of {saved.stem} from an earlier session exists. Recover it?")
    if answer != QMessageBox.Yes:
        saved.unlink(missing_ok=True)
        return project
    recovered = Project.load(saved)
    recovered.path = project.path
    return recovered


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="choreo-studio", description="The Choreo Studio desktop application.")
    parser.add_argument("file", nargs="?", help="a song or a .choreo project (default: the built-in demo)")
    args = parser.parse_args(argv)
    from PySide6.QtGui import QSurfaceFormat
    from PySide6.QtWidgets import QApplication, QMessageBox
    QSurfaceFormat.setDefaultFormat(gl_format())
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Choreo Studio")
    from core.errors import ChoreoError
    from .window import MainWindow
    try:
        project = recover(make_project(args.file), None)
    except ChoreoError as exc:
        QMessageBox.critical(None, "Choreo Studio", str(exc))
        print(f"choreo-studio: error: {exc}", file=sys.stderr)
        return 1
    window = MainWindow(project)
    window.show()
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
