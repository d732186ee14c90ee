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


def make_project(path: str | None, library: str | None = None):
    """The Project for a song or project file, or the demo; a song dances with ``library`` (a
    library file or folder; None: the demo's)."""
    from core.project import Project
    if path is None:
        from resources.demo import demo_song
        return Project(song_path=str(demo_song()))
    if path.endswith(".choreo"):
        return Project.load(path)
    from core.fileio import not_a_file
    why = not_a_file(path)
    if why:
        from core.errors import AudioError
        raise AudioError(f"{path}: {why}")
    return Project(song_path=path, library_path=library)


def last_library() -> str | None:
    """The library the user last imported in the studio (its settings), while it is still there."""
    from PySide6.QtCore import QSettings
    path = QSettings("ChoreoStudio", "ChoreoStudio").value("library")
    return str(path) if path and Path(str(path)).exists() else None


# what the user edits in a document (not its file names or the plan the engine derives)
EDIT_FIELDS = ("grid", "pins", "likes", "feedback", "search", "method", "method_parameters", "tags")


def recover(project, parent):
    """Offer the autosaved copy of ``project`` when one survived a crash, holds edits the
    document does not, and is newer than the document's last save; otherwise drop it."""
    from PySide6.QtWidgets import QMessageBox
    from core.errors import ChoreoError
    from core.project import Project
    from .window import autosave_path
    saved = autosave_path(project)
    if not saved.is_file():
        return project
    document = Path(project.path) if project.path else None
    try:
        recovered = Project.load(saved)
    except ChoreoError:
        recovered = None  # a damaged autosave has nothing to offer
    edits = lambda p: {k: p.to_json()[k] for k in EDIT_FIELDS}
    if recovered is None or edits(recovered) == edits(project) or \
            document is not None and document.is_file() and saved.stat().st_mtime <= document.stat().st_mtime:
        saved.unlink(missing_ok=True)
        return project
    answer = QMessageBox.question(parent, "Choreo Studio",
                                  f"{Path(project.path or project.song_path).name} has unsaved changes from an "
                                  "earlier session that did not close. Recover them?")
    if answer != QMessageBox.Yes:
        saved.unlink(missing_ok=True)
        return project
    recovered.path = project.path
    return recovered


def studio_window(file: str | None):
    """The studio's window on ``file`` (a song, danced with the library last imported, or a
    project; None: the demo), with the work an earlier session lost offered back (``recover``):
    a recovered document is a modified one."""
    from .window import MainWindow
    opened = make_project(file, last_library())
    project = recover(opened, None)
    return MainWindow(project, modified=project is not opened)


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
    try:
        window = studio_window(args.file)
    except ChoreoError as exc:
        QMessageBox.critical(None, "Choreo Studio", str(exc))
        print(f"choreo-studio: error: {exc}", file=sys.stderr)
        return 1
    window.show()
    code = app.exec()
    finish_workers()
    return code


def finish_workers() -> None:
    """After the window closed: the workers it cancelled end before Qt does (a worker left
    running would report to objects Qt has deleted)."""
    from PySide6.QtCore import QThreadPool
    QThreadPool.globalInstance().waitForDone(10000)


if __name__ == "__main__":
    sys.exit(main())
