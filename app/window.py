"""The main window: timeline, viewport, candidate grid, inspector, transport, files, undo."""
from __future__ import annotations

import logging
import threading
from pathlib import Path

import numpy as np
from PySide6.QtCore import QSettings, Qt, QTimer
from PySide6.QtGui import QAction, QActionGroup, QKeySequence, QUndoCommand, QUndoStack
from PySide6.QtWidgets import (QDockWidget, QFileDialog, QLabel, QMainWindow, QMessageBox, QProgressBar,
                               QProgressDialog, QScrollArea, QSplitter, QToolBar)

from core import kernels
from core.cache import cache_dir
from core.errors import ChoreoError
from core.music.beats import TRACKER_NAMES
from core.logs import logged_warnings
from core.plan import cost_text
from core.project import (NO_LIBRARY, UNDO_LIMIT, Project, clear_pins, set_grid, set_method, set_parameters, set_pin,
                          set_tags, toggle_like)

from .audio import Player
from .candidates import CandidateGrid
from .inspector import Inspector
from .tasks import run_task
from .timeline import Timeline
from .viewport import DanceView

log = logging.getLogger(__name__)
AUTOSAVE_SECONDS = 30


class DocCommand(QUndoCommand):
    """A core command on the Qt undo stack."""

    def __init__(self, project: Project, command) -> None:
        super().__init__(command.text)
        self.project, self.command = project, command

    def redo(self) -> None:
        self.command.do(self.project)

    def undo(self) -> None:
        self.command.undo(self.project)


def autosave_path(project: Project) -> Path:
    """Where the document's autosave goes: named after its file, keyed by the file's full path
    (two documents of one name never share one)."""
    import hashlib
    document = Path(project.path or project.song_path).resolve()
    digest = hashlib.sha1(str(document).encode()).hexdigest()[:10]
    return cache_dir() / "autosave" / f"{document.stem}-{digest}.choreo"


def default_size(available) -> tuple[int, int]:
    """The first size of the window: roomy, but inside the screen (a 1366 x 768 laptop included)."""
    return min(1360, available.width() - 20), min(820, available.height() - 60)


def time_readout(t: float, grid) -> str:
    """``mm:ss.s  bar.beat`` of time ``t`` on a beat grid (bars as the timeline numbers them,
    beats counted from 1 within the bar)."""
    minutes, seconds = divmod(max(t, 0.0), 60.0)
    text = f"{int(minutes):02d}:{seconds:04.1f}"
    bar = np.searchsorted(grid.bars[:, 0], t, side="right") - 1
    if 0 <= bar < len(grid.bars) and t < grid.bars[bar, 1]:
        beat = int(np.sum((grid.beats >= grid.bars[bar, 0] - 1e-6) & (grid.beats <= t + 1e-6)))
        text += f"  bar {bar}.{max(beat, 1)}"
    return text


class MainWindow(QMainWindow):
    def __init__(self, project: Project, modified: bool = False) -> None:
        """``modified``: the document holds changes its file does not (recovered from an autosave)."""
        super().__init__()
        self.project = project
        self.undo = QUndoStack(self)
        self.undo.setUndoLimit(UNDO_LIMIT)
        if modified:
            self.undo.resetClean()  # modified until saved, with nothing to undo
        self.autosaves: set[Path] = set()  # every autosave this window wrote (a Save As renames it)
        self.player = Player()
        self.selected_bar: int | None = None
        self.previewing: str | None = None  # the candidate shown large in the viewport
        self.exporting = False
        self.closed = False
        self.generate_again = False  # a Generate asked for while one was running
        self.candidates_of: dict[int, list[str]] = {}
        self.busy = False
        self.searching = False  # a feedback round is being found on a worker
        self.generation_cancel: threading.Event | None = None  # stops the Generate running
        self.searches = 0  # counts the changes that make a round found before them stale
        self.preparing: threading.Event | None = None  # stops the idle work after a generate, while it runs
        self.ready = False
        self.positions: np.ndarray | None = None
        self.settings = QSettings("ChoreoStudio", "ChoreoStudio")

        self.viewport = DanceView(self)
        self.viewport.clock = self.player.position
        self.timeline = Timeline(self)
        # the timeline holds the keyboard: the main shortcuts (S, Return, Left/Right, Space) act
        # wherever focus is, except in an editor while the user types in it
        self.timeline.setFocusPolicy(Qt.StrongFocus)
        split = QSplitter(Qt.Vertical)
        split.addWidget(self.viewport)
        split.addWidget(self.timeline)
        split.setSizes([520, 160])
        self.setCentralWidget(split)
        self.grid = CandidateGrid(self)
        self.inspector = Inspector(self)
        docks = []
        for title, widget in (("Candidates", self.grid), ("Inspector", self.inspector)):
            # scrolled, so that no panel's content can push the window past the user's size
            scroll = QScrollArea()
            scroll.setWidget(widget)
            scroll.setWidgetResizable(True)
            scroll.setFrameShape(QScrollArea.NoFrame)
            scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
            dock = QDockWidget(title, self)
            dock.setObjectName(title)
            dock.setWidget(scroll)
            self.addDockWidget(Qt.RightDockWidgetArea, dock)
            docks.append(dock)
        self.resizeDocks(docks, [480, 480], Qt.Horizontal)
        self.resizeDocks(docks, [450, 270], Qt.Vertical)  # room for two rows of previews
        self.time_label = QLabel("")
        self.time_label.setObjectName("time-readout")
        self.time_label.setToolTip("Playhead: minutes:seconds and bar.beat")
        self.library_label = QLabel("")
        self.library_label.setObjectName("library-name")
        self.audio_label = QLabel(self.player.message)
        self.load_progress = QProgressBar()
        self.load_progress.setObjectName("load-progress")
        self.load_progress.setMinimumWidth(320)
        self.load_progress.hide()
        self.statusBar().addPermanentWidget(self.load_progress)
        self.statusBar().addPermanentWidget(self.library_label)
        self.statusBar().addPermanentWidget(self.time_label)
        self.statusBar().addPermanentWidget(self.audio_label)
        self._actions()
        self._connect()
        self.resize(*default_size(self.screen().availableGeometry()))
        self.update_title()

        self.frame_timer = QTimer(self)
        self.frame_timer.timeout.connect(self._tick)
        self.frame_timer.start(16)
        self.autosave_timer = QTimer(self)
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start(AUTOSAVE_SECONDS * 1000)
        self.project.subscribe(self.on_project_changed)
        self.timeline.setFocus()
        self.load_document()

    # -- building -------------------------------------------------------------------------------------
    def _action(self, menu, text, slot, shortcut=None, tip=None) -> QAction:
        act = QAction(text, self)
        if shortcut:
            act.setShortcut(QKeySequence(shortcut))
        if tip:
            act.setStatusTip(tip)
        act.triggered.connect(slot)
        menu.addAction(act)
        return act

    def _actions(self) -> None:
        bar = self.menuBar()
        f = bar.addMenu("&File")
        self._action(f, "&Open song…", self.open_song, "Ctrl+Shift+O")
        self._action(f, "Open/import &library…", self.open_library, "Ctrl+L")
        self._action(f, "&Open project…", self.open_project, QKeySequence.Open)
        self.recent_menu = f.addMenu("Recent files")
        self._action(f, "&Save project", self.save, QKeySequence.Save)
        self._action(f, "Save project &as…", self.save_as, QKeySequence.SaveAs)
        f.addSeparator()
        self._action(f, "Export &BVH…", self.export_bvh, "Ctrl+E")
        self._action(f, "Export &video…", self.export_video, "Ctrl+Shift+E")
        f.addSeparator()
        self._action(f, "&Quit", self.close, QKeySequence.Quit)
        e = bar.addMenu("&Edit")
        undo = self.undo.createUndoAction(self, "&Undo")
        undo.setShortcut(QKeySequence.Undo)
        redo = self.undo.createRedoAction(self, "&Redo")
        redo.setShortcut(QKeySequence.Redo)
        e.addAction(undo)
        e.addAction(redo)
        e.addSeparator()
        self._action(e, "&Lock/unlock bar", self.toggle_lock, "K", "Pin the bar's current segment, or unpin it")
        self._action(e, "&Unpin bar", self.unpin, "U")
        self._action(e, "&Clear all pins", self.clear_pins)
        c = bar.addMenu("&Choreograph")
        self.search_action = self._action(c, "&Search", self.search, "S")
        self._action(c, "S&et", self.set_selected, "Return")
        self.generate_action = self._action(c, "&Generate", self.generate, "G")
        self._action(c, "&Fewer candidates", lambda: self.change_count(-1), "-", "Fewer candidates per round")
        more = self._action(c, "&More candidates", lambda: self.change_count(+1), "+", "More candidates per round")
        more.setShortcuts([QKeySequence("+"), QKeySequence("=")])  # + without Shift too
        p = bar.addMenu("&Play")
        self.play_action = self._action(p, "&Play/Pause", self.play_pause, "Space")
        self._action(p, "&Stop", self.stop, "Ctrl+.")
        self.loop_action = self._action(p, "&Loop selected bar", self.toggle_loop, "Ctrl+R")
        self.loop_action.setCheckable(True)
        self._action(p, "&Next bar", lambda: self.step_bar(1), "Right")
        self._action(p, "P&revious bar", lambda: self.step_bar(-1), "Left")
        self._action(p, "Reset &camera", self.viewport.reset_camera, "Home")
        self.device_menu = p.addMenu("Output &device")
        self.device_menu.aboutToShow.connect(self._refresh_devices)
        h = bar.addMenu("&Help")
        self._action(h, "&About Choreo Studio", self.show_about)
        tb = QToolBar("Transport", self)
        tb.setObjectName("Transport")
        for act in (self.play_action, self.loop_action, self.search_action, self.generate_action):
            tb.addAction(act)
        self.addToolBar(tb)
        self._refresh_recent()

    def show_about(self) -> None:
        from core.about import about_text
        box = QMessageBox(QMessageBox.Information, "About Choreo Studio", about_text(), QMessageBox.Ok, self)
        box.setObjectName("about")
        box.open()

    def _connect(self) -> None:
        self.timeline.barClicked.connect(self.select_bar)
        self.timeline.seeked.connect(self.seek)
        self.grid.searchRequested.connect(self.search)
        self.grid.setRequested.connect(self.set_candidate)
        self.grid.likeToggled.connect(self.toggle_like)
        self.grid.previewRequested.connect(self.preview_candidate)
        self.grid.countChanged.connect(self.change_count)
        self.inspector.gridChanged.connect(lambda v: self.push(set_grid(self.project, **v)))
        self.inspector.parametersChanged.connect(self.change_parameters)
        self.inspector.methodChanged.connect(self.change_method)
        self.inspector.tagsChanged.connect(self.change_tags)
        self.inspector.editingDone.connect(self.timeline.setFocus)
        self.inspector.momentChosen.connect(self.seek)
        self.inspector.earlier.clicked.connect(lambda: self.shift_downbeat(-1))
        self.inspector.later.clicked.connect(lambda: self.shift_downbeat(1))
        self.inspector.half.clicked.connect(lambda: self.scale_tempo(0.5))
        self.inspector.double.clicked.connect(lambda: self.scale_tempo(2.0))
        self.inspector.two_thirds.clicked.connect(lambda: self.scale_tempo(2.0 / 3.0))
        self.inspector.three_halves.clicked.connect(lambda: self.scale_tempo(1.5))
        self.inspector.slower.clicked.connect(lambda: self.scale_tempo(0.99))
        self.inspector.faster.clicked.connect(lambda: self.scale_tempo(1.01))
        self.undo.cleanChanged.connect(lambda _: self.update_title())

    # -- messages ----------------------------------------------------------------------------------------
    def error(self, message: str) -> None:
        """Say what went wrong without blocking or losing anything."""
        self.statusBar().showMessage(message, 15000)
        box = QMessageBox(QMessageBox.Warning, "Choreo Studio", message, QMessageBox.Ok, self)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.open()
        self.last_error = message

    def status(self, message: str) -> None:
        self.statusBar().showMessage(message, 8000)

    def update_title(self) -> None:
        if self.closed:  # an editor's last commit as the window closes
            return
        name = Path(self.project.path).stem if self.project.path else Path(self.project.song_path).stem
        self.setWindowTitle(f"Choreo Studio - {name}{'' if self.undo.isClean() else ' *'}")
        library = self.project.library_path
        self.library_label.setText(f"Library: {Path(library).name if library else 'demo'}")
        self.library_label.setToolTip(library or "the built-in demo library")

    # -- loading ---------------------------------------------------------------------------------------
    def load_document(self, project: Project | None = None, remember: str | None = None) -> None:
        """Analyse ``project``'s song and load its library in a worker, then show (or make) the plan.

        A new document replaces the current one only once it has loaded: a failed open
        leaves the previous document as it was, and ``remember`` out of Recent files.
        """
        project = project or self.project
        first = project is self.project
        if first:
            self.ready = False
        self.busy = True
        self.status("Loading song and library…")

        def work(progress):
            progress(0.05, "analysing the song (beats, bars, meter)")
            with logged_warnings() as heard:  # e.g. a file that decodes short, also from the cache
                song = project.song
            outside = project.outside_song()
            progress(0.5, "loading the dance library")
            job = project.generation_job()
            progress(0.8, "making the dance")
            plan = project.restore_plan()
            made = job.stitched(plan) if plan is not None else \
                job.run(lambda f, m: progress(0.8 + 0.15 * f, m))
            progress(0.95, "decoding the song for playback")
            from core.music.audio import load_playback
            return song, job, made, self.player.converted(*load_playback(project.song_path)), outside, heard

        def done(result):
            song, job, made, (samples, rate), outside, heard = result
            if outside:  # bars past the song's end: what the plan left out already, now said
                project.drop_outside_song()
                self.error("The project opened, but some of its fields were dropped:\n" + "\n".join(outside))
            self.busy = False
            self.load_progress.hide()
            if project is not self.project:
                self.adopt(project)
            if remember:
                self._remember(remember)
            self.player.load(samples, rate)
            self.show_song(fit=True)
            self.project.adopt(made)
            self.show_warnings(heard + made.warnings)
            self.ready = True
            # the layer steps' compiled loop, once the studio is up (its 0.6 s held up the launch)
            kernels.load_in_background()
            if self.generate_again:  # asked for while the document loaded
                self.generate_again = False
                self.generate()
            else:  # the plan made or restored is the first generate's: its first pin change, too
                self.prepare_edits(job)
            self.status(f"Ready: {song.n_bars} bars at {song.grid.tempo:.1f} bpm, {len(project.library)} segments")

        self.load_progress.setValue(0)
        self.load_progress.show()
        self.run(work, done, self._failed, self._loading)

    def _loading(self, fraction: float, message: str) -> None:
        """Long first-time work (a song never analysed, a library never imported) says what it does."""
        self.load_progress.setValue(int(100 * fraction))
        self.load_progress.setFormat(f"{message}\N{HORIZONTAL ELLIPSIS} %p%")
        self.status(message)

    def _failed(self, message: str) -> None:
        self.busy = False
        self.load_progress.hide()
        self.error(message)

    def show_song(self, fit: bool = False) -> None:
        song = self.project.song
        self.timeline.set_song(song.features.duration, song.features.frame_times, song.features.rms,
                               song.grid.beats, song.grid.bars, fit)
        self.inspector.show_parameters(song.grid.beats_per_bar, self.project.method, self.project.parameters_of(),
                                       self.project.rho)
        lib = self.project.library
        self.inspector.show_tags(sorted({(k, v) for d in lib.dances for k, v in d.tags.items()}), self.project.tags)
        self.refresh_bars()

    # -- document changes ------------------------------------------------------------------------------
    def on_project_changed(self, event: str) -> None:
        if event == "plan":
            self.show_dance()
        elif event in ("grid", "parameters", "library"):
            # candidates were found on the old grid, method, filter or library: no bar is
            # selected any more, in every panel
            self.candidates_of.clear()
            self.grid.clear()
            self.selected_bar = None
            self.searches += 1
            try:
                self.show_song()
            except ChoreoError as exc:
                self.error(str(exc))
                return
            self.generate()
        self.refresh_bars()
        if event in ("likes", "pins"):
            self.refresh_strip()
        self.update_title()

    def show_dance(self) -> None:
        dance = self.project.stitched()
        if dance is None:
            return
        self.positions = dance.positions
        self.previewing = None
        self.viewport.clock = self.player.position
        self.viewport.set_dance(dance.motion.skeleton, self.positions, dance.motion.fps)
        # the picture first; the report (a second stitch and the metrics) follows from a worker
        project = self.project

        def shown(report):
            if project is self.project and project.stitched() is dance:
                self.inspector.show_quality(report)

        self.run(lambda progress: project.dance_quality(dance), shown, self.error)

    def refresh_bars(self) -> None:
        if not self.project.song_analysed:
            return
        lib = self.project.library
        labels, sources = [], []
        for q in range(self.project.song.n_bars):
            p = self.project.bar_placement(q)
            if q in self.project.pins:
                labels.append(self.project.pins[q])
                sources.append(lib.dances[lib.segments[lib.index(self.project.pins[q])].dance].name)
            elif p is not None:
                labels.append(p.segment or f"{p.dance}@{p.source_start:.1f}s")
                sources.append(p.dance)
            else:
                labels.append("")
                sources.append("")
        self.timeline.set_bars(labels, set(self.project.pins), self.selected_bar, sources)
        self.show_inspector()

    def show_inspector(self) -> None:
        song = self.project.song
        f = song.features
        detected = f"detected {f.meter}, confidence {f.meter_confidence:.2f}"
        values = {"tempo": f"{song.grid.tempo:.1f} bpm",
                  "meter": f"{song.grid.beats_per_bar} beats per bar ({detected})",
                  "beats": TRACKER_NAMES.get(f.tracker, f.tracker), "bars": str(song.n_bars)}
        q = self.selected_bar
        p = self.project.bar_placement(q) if q is not None and q < song.n_bars else None
        pin = self.project.pins.get(q)
        if pin is not None and (p is None or p.segment != pin):
            # pinned (or unpinned by undo) since the last Generate: the document's pin, not the old plan
            lib = self.project.library
            dance = lib.dances[lib.segments[lib.index(pin)].dance].name
            values.update({"bar": f"{q} (pinned; Generate to refill the others)", "segment": pin,
                           "dance": dance, "connect": "-", "music": "-", "stretch": "-"})
        elif p is not None:
            values.update({"bar": f"{q}{' (pinned)' if pin is not None else ''}",
                           "segment": p.segment or f"{p.source_start:.2f}-{p.source_end:.2f} s",
                           "dance": p.dance + (" (mirrored)" if p.mirrored else ""),
                           "connect": p.cost.get("connect", "-"), "music": p.cost.get("music", "-"),
                           "stretch": f"x{p.stretch_factor:.2f}"})
        self.inspector.show_values(values)

    def run(self, work, done, failed, progress=None):
        """``run_task`` whose answers are dropped once the window has closed: a worker that
        finishes during or after quitting must not touch widgets Qt has deleted."""
        alive = lambda fn: (lambda *a: None if self.closed else fn(*a))
        return run_task(work, alive(done), alive(failed), progress and alive(progress))

    def push(self, command) -> None:
        if self.closed:  # an editor's last commit as the window goes: no document to edit
            return
        try:
            self.undo.push(DocCommand(self.project, command))
        except ChoreoError as exc:
            self.error(str(exc))

    # -- bars and candidates ------------------------------------------------------------------------
    def select_bar(self, q: int) -> None:
        self.end_preview()
        self.selected_bar = q
        self.refresh_bars()
        if self.ready and q not in self.candidates_of:
            self.search()
        elif q in self.candidates_of:
            self.show_candidates(q, self.candidates_of[q])

    def refresh_strip(self) -> None:
        q = self.selected_bar
        self.grid.refresh(self.project.likes.get(q, []), self.project.pins.get(q))

    def preview_candidate(self, segment_id: str) -> None:
        """Loop the selected candidate large in the viewport until the dance plays or another bar is chosen."""
        if self.selected_bar is None:
            return
        self.player.pause()
        self.viewport.clock = None
        self.viewport.set_dance(*self.project.preview(self.selected_bar, segment_id))
        self.previewing = segment_id
        self.status(f"Previewing {segment_id} on bar {self.selected_bar}: Return pins it, Space plays the dance")

    def end_preview(self) -> None:
        if self.previewing is not None:
            self.previewing = None
            self.viewport.clock = self.player.position
            if self.positions is not None:
                dance = self.project.dance()
                self.viewport.set_dance(dance[0].skeleton, self.positions, dance[0].fps)

    def step_bar(self, d: int) -> None:
        if not self.project.song_analysed:
            return
        q = 0 if self.selected_bar is None else int(np.clip(self.selected_bar + d, 0, self.project.song.n_bars - 1))
        self.select_bar(q)
        self.seek(float(self.project.song.grid.bars[q, 0]))

    def search(self) -> None:
        """The selected bar's next feedback round, found on a worker with its previews (the window
        and the previews go on meanwhile), shown when it comes back."""
        if self.selected_bar is None or not self.ready:
            self.status("Select a bar first")
            return
        if self.searching:
            return
        self.searching = True
        self.statusBar().showMessage("Searching…")
        project, bar, searches = self.project, self.selected_bar, self.searches

        def work(progress):
            result = project.next_round(bar)
            ids = [project.library.segments[m].id for m in result.candidates]
            return result, ids, [project.preview(bar, i) for i in ids]

        def done(found):
            self.searching = False
            self.statusBar().clearMessage()
            if project is not self.project or searches != self.searches:
                return  # found on another document, grid, method or filter
            result, ids, clips = found
            project.record_round(bar, result)
            self.candidates_of[bar] = ids
            self.last_search = result
            if bar == self.selected_bar:
                self.show_candidates(bar, ids, result.round, result.diversity, clips)
            # made while the user looks at the candidates, so that the bar's next round computes none
            self.run(lambda progress: project.ready_next_round(result), lambda *_: None, self.error)

        def failed(message):
            self.searching = False
            self.error(message)

        self.run(work, done, failed)

    def show_candidates(self, q: int, ids: list[str], round_index: int | None = None,
                        diversity: float | None = None, clips: list | None = None) -> None:
        lib = self.project.library
        clips = clips or [self.project.preview(q, segment_id) for segment_id in ids]
        from core.search import diversity as div
        state = self.project.feedback.get(q, {"round": 1})
        self.grid.show_candidates(q, state["round"] - 1 if round_index is None else round_index,
                                  div(lib, [lib.index(i) for i in ids]) if diversity is None else diversity,
                                  ids, clips, self.project.likes.get(q, []), self.project.pins.get(q))

    def toggle_like(self, segment_id: str) -> None:
        if self.selected_bar is not None:
            self.push(toggle_like(self.project, self.selected_bar, segment_id))

    def set_candidate(self, segment_id: str) -> None:
        if self.selected_bar is not None:
            self.push(set_pin(self.project, self.selected_bar, segment_id))
            self.status(f"Pinned {segment_id} to bar {self.selected_bar}; press Generate to refill the others")

    def set_selected(self) -> None:
        if self.grid.selected:
            self.set_candidate(self.grid.selected)

    def change_count(self, delta: int) -> None:
        n = int(np.clip(self.project.count + delta, 4, 8))
        if n != self.project.count:
            self.project.count = n  # a view setting, not an edit worth an undo step
            self.status(f"{n} candidates per round")

    def unpin(self) -> None:
        if self.selected_bar is not None and self.selected_bar in self.project.pins:
            self.push(set_pin(self.project, self.selected_bar, None))

    def toggle_lock(self) -> None:
        q = self.selected_bar
        if q is None or self.project.plan is None:
            return
        if q in self.project.pins:
            self.unpin()
            return
        p = self.project.bar_placement(q)
        if p.segment is None:
            self.error(f"bar {q} is danced by a span of {p.dance}, not by one library segment; "
                       "pick a candidate and Set it to pin the bar")
            return
        self.push(set_pin(self.project, q, p.segment))

    def clear_pins(self) -> None:
        self.push(clear_pins(self.project))

    def change_parameters(self, values: dict) -> None:
        held = {**self.project.parameters_of(), "rho": self.project.rho, "count": self.project.count}
        if not any(held.get(k) != v for k, v in values.items()):
            return
        try:
            self.push(set_parameters(self.project, **values))
        except ChoreoError as exc:  # a value the method refuses: said, and the editors show the document's
            self.error(str(exc))
            self.inspector.show_parameters(self.project.song.grid.beats_per_bar if self.project.song_analysed
                                           else None, self.project.method, self.project.parameters_of(),
                                           self.project.rho)

    def change_tags(self, tags: dict) -> None:
        if tags != self.project.tags:
            self.push(set_tags(self.project, tags))

    def change_method(self, name: str) -> None:
        if name != self.project.method:
            self.push(set_method(self.project, name))

    def shift_downbeat(self, beats: int) -> None:
        grid = self.project.song.grid
        i = int(np.clip(grid.first_downbeat + beats, 0, len(grid.beats) - 2))
        self.push(set_grid(self.project, first_downbeat=float(grid.beats[i])))

    def scale_tempo(self, factor: float) -> None:
        self.push(set_grid(self.project, tempo_factor=self.project.tempo_factor * factor))

    # -- generate ----------------------------------------------------------------------------------------
    def generate(self) -> None:
        if not self.project.song_analysed:
            return
        if self.busy or self.preparing is not None:  # e.g. the method changed again: run after it
            if self.preparing is not None:
                self.preparing.set()  # the idle work gives way at once
            self.generate_again = True
            return
        self.busy = True
        self.statusBar().showMessage("Generating…")  # kept until the work ends, however long
        # what the worker computes is fixed here (``GenerationJob``): the document may change while
        # it runs (the method chosen again, say), and a plan of a method the dialog below was not
        # made for would train a model with no progress shown
        project = self.project
        try:
            job = project.generation_job()
        except ChoreoError as exc:
            self.busy = False
            self.error(str(exc))
            return
        cancel = self.generation_cancel = threading.Event()  # also set when the window closes
        dialog = None
        if job.needs_preparation():  # e.g. a model to train on this library, once
            dialog = QProgressDialog(f"Preparing {job.method.title} for this library…", "Cancel", 0, 1000, self)
            dialog.setObjectName("method-preparation")
            dialog.setWindowModality(Qt.WindowModal)
            dialog.setAutoClose(False)
            dialog.setAutoReset(False)
            dialog.canceled.connect(cancel.set)  # the Cancel button and Escape
            dialog.show()

        def finish():
            self.busy = False
            if dialog is not None:
                dialog.close()
            if self.generate_again:
                self.generate_again = False
                QTimer.singleShot(0, self.generate)

        def done(made):
            again = self.generate_again
            finish()
            if project is not self.project:
                return
            project.adopt(made)
            self.show_warnings(made.warnings)
            self.status(f"Generated with {made.plan.method}: {len(made.plan.placements)} placements"
                        + cost_text(made.plan))
            if not again:
                self.prepare_edits(job)

        def failed(message):
            finish()
            self.status(message) if cancel.is_set() else self.error(message)

        def progress(fraction, message):
            if dialog is not None and not cancel.is_set():
                dialog.setValue(int(1000 * fraction))
                dialog.setLabelText(message)
                self.statusBar().showMessage(message)  # the status bar says what the dialog says

        self.run(lambda report: job.run(report, cancel.is_set), done, failed, progress)

    def show_warnings(self, warnings: list[str]) -> None:
        """What the engine warned about while it made the dance (it was made all the same)."""
        if warnings:
            self.statusBar().showMessage(warnings[-1], 15000)
            box = QMessageBox(QMessageBox.Information, "Choreo Studio",
                              "The dance was made, with these warnings:\n\n" + "\n".join(warnings), QMessageBox.Ok, self)
            box.setObjectName("generation-warnings")
            box.setAttribute(Qt.WA_DeleteOnClose)
            box.open()

    def prepare_edits(self, job) -> None:
        """Idle time after a generate: the method readies itself for the next pin change
        (``GenerationJob.prepare_edits``) on a worker; a generate asked for meanwhile stops it and
        runs after it. It only saves time later, so a failure is logged, not shown."""
        stop = self.preparing = threading.Event()

        def finish(_=None):
            self.preparing = None
            if self.generate_again:
                self.generate_again = False
                QTimer.singleShot(0, self.generate)

        def failed(message):
            log.warning("readying %s for the next change failed: %s", job.method.name, message)
            finish()

        self.run(lambda progress: job.prepare_edits(stop.is_set), finish, failed)

    # -- transport ------------------------------------------------------------------------------------------
    def _tick(self) -> None:
        t = self.player.position()
        if self.player.playing or self.timeline.playhead != t:
            self.timeline.set_playhead(t)
        if self.project.song_analysed:
            self.time_label.setText(time_readout(t, self.project.song.grid))
        if not self.exporting:  # the export's renderer and encoder get both cores meanwhile
            self.viewport.tick()
            # the looping previews rest while a worker computes (a training takes minutes) and
            # behind a dialog or another application
            if self.isActiveWindow() and not self.busy:
                self.grid.tick()

    def _refresh_devices(self) -> None:
        """The output devices as PortAudio sees them now, the one that plays checked."""
        from .audio import output_devices
        self.device_menu.clear()
        group = QActionGroup(self.device_menu)
        choices = [(None, "System default")] + [(d["index"], f"{d['name']} ({d['hostapi_name']}, "
                                                             f"{d['default_samplerate']:.0f} Hz)")
                                                for d in output_devices()]
        for index, text in choices:
            act = self._action(self.device_menu, text, lambda _=False, i=index: self.choose_device(i))
            act.setCheckable(True)
            act.setChecked(index == self.player.device)
            group.addAction(act)

    def choose_device(self, index: int | None) -> None:
        self.player.set_device(index)
        self.audio_label.setText(self.player.message)
        self.status(self.player.message)

    def play_pause(self) -> None:
        self.end_preview()
        if self.player.playing:
            self.player.pause()
        else:
            self.player.play()
            self.audio_label.setText(self.player.message)

    def stop(self) -> None:
        self.player.stop()
        self.timeline.set_playhead(0.0)

    def seek(self, t: float) -> None:
        self.end_preview()
        self.player.seek(t)
        self.timeline.set_playhead(self.player.position())

    def toggle_loop(self, on: bool) -> None:
        if on and self.selected_bar is not None:
            a, b = self.project.song.grid.bars[self.selected_bar]
            self.player.loop = (float(a), float(b))
            self.seek(float(a))
        else:
            self.player.loop = None
            self.loop_action.setChecked(False)

    # -- files -------------------------------------------------------------------------------------------
    def _remember(self, path: str) -> None:
        recent = [p for p in (self.settings.value("recent", []) or []) if p != path]
        self.settings.setValue("recent", [path] + recent[:9])
        self._refresh_recent()

    def _refresh_recent(self) -> None:
        self.recent_menu.clear()
        for path in self.settings.value("recent", []) or []:
            self._action(self.recent_menu, path, lambda _=False, p=path: self.open_path(p))

    def maybe_save(self) -> bool:
        """Before the document is replaced or the window closes: True to go on (saved, or the
        changes discarded), False when the user cancels or the save fails."""
        if self.undo.isClean():
            return True
        box = QMessageBox(QMessageBox.Question, "Choreo Studio", "Save the changes to this project?",
                          QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, self)
        box.setObjectName("unsaved-changes")
        answer = box.exec()
        return answer == QMessageBox.Discard or (answer == QMessageBox.Save and self.save())

    def open_path(self, path: str) -> None:
        if not self.maybe_save():
            return
        try:
            project = Project.load(path) if path.endswith(".choreo") else Project(song_path=path)
        except ChoreoError as exc:
            self.error(str(exc))
            return
        if not self.relink(project):
            return
        self.replace_project(project, remember=path)
        if project.load_warnings:
            self.error("The project opened, but some of its fields were dropped:\n" + "\n".join(project.load_warnings))

    def relink(self, project: Project) -> bool:
        """Ask for files that have moved; False when the user gives up."""
        for missing in project.missing_files():
            if missing == NO_LIBRARY:
                found, _ = QFileDialog.getOpenFileName(self, "Which library does this project dance with?")
            else:
                found, _ = QFileDialog.getOpenFileName(self, f"Where is {Path(missing).name}?", str(Path(missing).parent))
            if not found:
                self.error(f"{missing or 'the library'}: not found; the project was not opened")
                return False
            if missing == project.song_path:
                project.song_path = found
            else:
                project.library_path = found
        return True

    def replace_project(self, project: Project, remember: str | None = None) -> None:
        """Open ``project`` in place of the current document once it has loaded."""
        self.load_document(project, remember)

    def adopt(self, project: Project) -> None:
        self.player.stop()
        self.project.unsubscribe(self.on_project_changed)
        self.project = project
        self.project.subscribe(self.on_project_changed)
        self.undo.clear()
        self.selected_bar = None
        self.candidates_of.clear()
        self.grid.clear()
        self.update_title()

    def open_song(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open song", "", "Audio (*.wav *.flac *.ogg *.mp3 *.m4a)")
        if path and self.maybe_save():
            self.replace_project(Project(song_path=path, library_path=self.project.library_path), remember=path)

    def open_project(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", "", "Choreo Studio project (*.choreo)")
        if path:
            self.open_path(path)

    def open_library(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Import a folder of BVH dances")
        if folder:
            self.import_library(folder)

    def import_library(self, folder: str) -> None:
        """Import a folder of dances in a worker (every core), with a progress dialog that can cancel;
        the built library lives in the cache, keyed by the folder's content, not in the folder."""
        from core.library import build_library
        if not self.maybe_save():
            return
        cancel = threading.Event()
        dialog = QProgressDialog("Importing dances…", "Cancel", 0, 100, self)
        dialog.setObjectName("import-progress")
        dialog.setWindowModality(Qt.WindowModal)
        dialog.canceled.connect(cancel.set)
        dialog.show()

        def work(progress):
            return build_library(folder, progress=progress, cancelled=cancel.is_set)

        def done(lib):
            dialog.close()
            dropped = self.project.use_library(lib, folder)
            self.settings.setValue("library", folder)  # a song opened next dances with it
            # the history's pins and likes name the old library's moves: it cannot be undone into
            self.undo.clear()
            self.undo.resetClean()
            self.status(f"Library {folder}: {len(lib)} segments"
                        + (f"; {dropped} pins and likes of moves it lacks were removed" if dropped else ""))
            if lib.skipped:
                self.show_skipped(folder, lib.skipped)
            self.generate()

        def failed(message):
            dialog.close()
            self.status(message) if "cancelled" in message else self._failed(message)

        self.import_task = self.run(work, done, failed,
                                    lambda f, m: (dialog.setValue(int(f * 100)), dialog.setLabelText(m)))

    def show_skipped(self, folder: str, skipped: list[tuple[str, str]]) -> None:
        """Say which files of an imported folder were left out, and why (the rest was imported)."""
        names = "\n".join(f"\N{BULLET} {Path(f).name}" for f, _ in skipped)
        box = QMessageBox(QMessageBox.Warning, "Choreo Studio",
                          f"{len(skipped)} file(s) of {folder} could not be imported and were skipped; "
                          f"the other dances were imported.\n\n{names}", QMessageBox.Ok, self)
        box.setObjectName("import-skipped")
        box.setDetailedText("\n".join(why for _, why in skipped))
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.open()

    def save(self) -> bool:
        if self.project.path is None:
            return self.save_as()
        try:
            self.project.save()
        except (ChoreoError, OSError) as exc:
            self.error(f"could not save: {exc}")
            return False
        self.undo.setClean()
        self.remove_autosaves()
        self.status(f"Saved {self.project.path}")
        self._remember(self.project.path)
        self.update_title()
        return True

    def save_as(self) -> bool:
        path, _ = QFileDialog.getSaveFileName(self, "Save project", "", "Choreo Studio project (*.choreo)")
        if not path:
            return False
        self.project.path = path if path.endswith(".choreo") else path + ".choreo"
        return self.save()

    def autosave(self) -> None:
        if self.undo.isClean():
            return
        path = autosave_path(self.project)
        saved_path = self.project.path
        try:
            self.project.save(path)
            self.autosaves.add(path)
        except (ChoreoError, OSError):
            pass
        finally:
            self.project.path = saved_path

    def remove_autosaves(self) -> None:
        """The document is saved or closed cleanly: no autosave of it, under any of its names, is left."""
        for path in self.autosaves | {autosave_path(self.project)}:
            path.unlink(missing_ok=True)
        self.autosaves.clear()

    def export_bvh(self, path: str | None = None) -> None:
        from core.motion.bvh import write_bvh
        dance = self.project.dance()
        if dance is None:
            self.error("nothing to export yet: generate a dance first")
            return
        path = path or QFileDialog.getSaveFileName(self, "Export BVH", "", "BVH (*.bvh)")[0]
        if path:
            try:
                notes = write_bvh(path, dance[0])
            except OSError as exc:
                self.error(f"{path}: {exc.strerror or exc}")
                return
            self.status(f"Exported {path}" + (f" ({'; '.join(notes)})" if notes else ""))

    def export_video(self, path: str | None = None, size=(1280, 720)) -> None:
        from core.export.video import export_video
        dance = self.project.dance()
        if dance is None:
            self.error("nothing to export yet: generate a dance first")
            return
        path = path or QFileDialog.getSaveFileName(self, "Export video", "", "MP4 video (*.mp4)")[0]
        if not path:
            return
        cancel = threading.Event()
        dialog = QProgressDialog("Rendering video…", "Cancel", 0, 1000, self)
        dialog.setWindowModality(Qt.WindowModal)
        dialog.canceled.connect(cancel.set)
        dialog.show()
        motion, song = dance[0], self.project.song_path

        def work(progress):
            return export_video(motion, path, song, size, 30.0,
                                progress=lambda f: (progress(f, ""), not cancel.is_set())[1])

        def done(out):
            self.exporting = False
            dialog.close()
            self.status(f"Exported {out}")

        def failed(message):
            self.exporting = False
            dialog.close()
            self.status(message) if "cancelled" in message else self.error(message)

        self.exporting = True
        self.video_task = self.run(work, done, failed, lambda f, m: dialog.setValue(int(f * 1000)))

    def closeEvent(self, event) -> None:
        if not self.maybe_save():
            event.ignore()
            return
        self.closed = True
        for work in (self.preparing, self.generation_cancel):  # a worker still running stops at once
            if work is not None:
                work.set()
        self.frame_timer.stop()
        self.autosave_timer.stop()
        self.project.unsubscribe(self.on_project_changed)
        self.player.stop()
        self.remove_autosaves()
        event.accept()
