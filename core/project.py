"""The Project document: what the user edits, its file format, and undoable commands.

The document knows nothing of Qt. Views subscribe with ``project.subscribe(fn)``
and are called with an event name ("pins", "likes", "grid", "parameters",
"plan", "feedback", "song", "library") after every change. Every user edit is a
Command pushed on ``project.history``, so it can be undone and redone.

File format (``.choreo``, JSON): ``{"format": "choreo-project", "version": 1,
"song": path, "library": path or null (the demo), "grid": {"beats_per_bar",
"first_downbeat" (s or null), "tempo_factor"}, "pins": {bar: segment id},
"likes": {bar: [ids]}, "feedback": {bar: {"round", "shown": [ids]}},
"parameters": {"beta", "rho", "count", "stretch_weight"}, "plan": [id per bar] or null}``.
Paths are stored as given and, for relinking, also relative to the project file.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import ChoreoError
from .fileio import atomic_write_text
from .fill import DEFAULT_BETA, DEFAULT_STRETCH_WEIGHT, Filler, Plan
from .library import Library, load_library
from .music.analysis import SongAnalysis, analyze_song
from .search import DEFAULT_COUNT, DEFAULT_RHO, SearchResult, relevance, search_round

FORMAT = "choreo-project"
VERSION = 1


class ProjectError(ChoreoError):
    pass


@dataclass
class Project:
    song_path: str
    library_path: str | None = None
    beats_per_bar: int = 4
    first_downbeat: float | None = None
    tempo_factor: float = 1.0
    pins: dict[int, str] = field(default_factory=dict)
    likes: dict[int, list[str]] = field(default_factory=dict)
    feedback: dict[int, dict] = field(default_factory=dict)
    beta: float = DEFAULT_BETA
    rho: float = DEFAULT_RHO
    count: int = DEFAULT_COUNT
    stretch_weight: float = DEFAULT_STRETCH_WEIGHT
    plan_ids: list[str] | None = None
    path: str | None = None

    def __post_init__(self) -> None:
        self.history = History(self)
        self._listeners: list[Callable[[str], None]] = []
        self._raw_song: SongAnalysis | None = None
        self._song: SongAnalysis | None = None
        self._song_key: tuple | None = None
        self._library: Library | None = None
        self._filler: Filler | None = None
        self._connect: np.ndarray | None = None
        self.plan: Plan | None = None
        self._dance = None

    # -- observation ---------------------------------------------------------------------------
    def subscribe(self, fn: Callable[[str], None]) -> None:
        self._listeners.append(fn)

    def changed(self, event: str) -> None:
        if event in ("grid", "parameters", "song", "library"):
            self._filler = None
        if event == "song":
            self._raw_song = self._song = None
        if event == "library":
            self._library, self._connect = None, None
        for fn in list(self._listeners):
            fn(event)

    # -- derived data ----------------------------------------------------------------------------
    @property
    def library(self) -> Library:
        if self._library is None:
            if self.library_path is None:
                from resources.demo import demo_library_path
                self._library = load_library(demo_library_path())
            else:
                self._library = load_library(self.library_path)
        return self._library

    @property
    def song(self) -> SongAnalysis:
        """The song on the document's grid (its meter, first downbeat and tempo corrections)."""
        key = (self.beats_per_bar, self.first_downbeat, self.tempo_factor)
        if self._song is None or self._song_key != key:
            if self._raw_song is None:
                self._raw_song = analyze_song(self.song_path, self.beats_per_bar)
            grid = self._raw_song.grid.with_meter(self.beats_per_bar)
            if self.first_downbeat is not None:
                grid = grid.with_meter(first_downbeat=int(np.argmin(np.abs(grid.beats - self.first_downbeat))))
            if self.tempo_factor != 1.0:
                grid = grid.scaled_tempo(self.tempo_factor)
            self._song, self._song_key = self._raw_song.regrid(grid), key
        return self._song

    @property
    def filler(self) -> Filler:
        if self._filler is None:
            song = self.song
            bars = song.grid.bars
            self._filler = Filler(self.library, song.bar_climax, bars[:, 1] - bars[:, 0], self.beta,
                                  self.stretch_weight, self._connect)
            self._connect = self._filler.connect
        return self._filler

    def pin_indices(self) -> dict[int, int]:
        lib = self.library
        return {q: lib.index(i) for q, i in self.pins.items() if q < self.song.n_bars}

    # -- operations ----------------------------------------------------------------------------------
    def generate(self) -> Plan:
        """Fill every unpinned bar (the exact fill); the plan is kept on the document."""
        return self.set_plan(self.compute_plan())

    def compute_plan(self) -> Plan:
        """The fill for the current pins, without changing the document (safe in a worker thread
        while the document is not edited; it only fills caches)."""
        return self.filler.solve(self.pin_indices())

    def set_plan(self, plan: Plan) -> Plan:
        self.plan = plan
        self.plan_ids = [p.segment_id for p in plan.placements]
        self._dance = None
        self.changed("plan")
        return plan

    def dance(self):
        """(Motion, seam frames) of the current plan stitched on the song, or None without a plan."""
        if self.plan is None:
            return None
        if self._dance is None:
            from .stitch import assemble
            self._dance = assemble(self.library, self.plan.segments, self.song.grid.bars,
                                   duration=self.song.features.duration)
        return self._dance

    def restore_plan(self) -> Plan | None:
        """The saved plan re-costed on the current song and library, or None when it no longer fits."""
        if not self.plan_ids or len(self.plan_ids) != self.song.n_bars:
            return None
        lib = self.library
        try:
            segments = np.array([lib.index(i) for i in self.plan_ids])
        except ChoreoError:
            return None
        self.plan = self.filler.plan_of(segments, set(self.pins))
        self._dance = None
        return self.plan

    def search(self, bar: int) -> SearchResult:
        """The next feedback round of ``bar`` with its current likes; records what it showed."""
        lib = self.library
        state = self.feedback.setdefault(bar, {"round": 0, "shown": []})
        shown = [lib.index(i) for i in state["shown"]]
        liked = [lib.index(i) for i in self.likes.get(bar, [])]
        result = search_round(lib, relevance(self.song.bar_rms, bar, lib), shown, liked, state["round"],
                              self.count, self.rho, self.filler.fits[bar])
        state["shown"] = state["shown"] + [lib.segments[m].id for m in result.candidates]
        state["round"] += 1
        self.changed("feedback")
        return result

    # -- files -----------------------------------------------------------------------------------
    def to_json(self) -> dict:
        base = Path(self.path).parent if self.path else None

        def rel(p: str | None) -> str | None:
            if p is None or base is None:
                return None
            try:
                return os.path.relpath(p, base)
            except ValueError:
                return None

        return {"format": FORMAT, "version": VERSION,
                "song": str(self.song_path), "song_relative": rel(self.song_path),
                "library": self.library_path, "library_relative": rel(self.library_path),
                "grid": {"beats_per_bar": self.beats_per_bar, "first_downbeat": self.first_downbeat,
                         "tempo_factor": self.tempo_factor},
                "pins": {str(k): v for k, v in sorted(self.pins.items())},
                "likes": {str(k): v for k, v in sorted(self.likes.items())},
                "feedback": {str(k): v for k, v in sorted(self.feedback.items())},
                "parameters": {"beta": self.beta, "rho": self.rho, "count": self.count,
                               "stretch_weight": self.stretch_weight},
                "plan": self.plan_ids}

    def save(self, path: str | os.PathLike | None = None) -> None:
        """Write the project as JSON, atomically."""
        if path is not None:
            self.path = str(path)
        if self.path is None:
            raise ProjectError("the project has no file name yet")
        atomic_write_text(self.path, json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Project":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ProjectError(f"{path}: cannot read project ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ProjectError(f"{path}: not a Choreo Studio project")
        if data.get("version", 0) > VERSION:
            raise ProjectError(f"{path}: made by a newer Choreo Studio (version {data['version']})")

        def locate(key: str) -> str | None:
            p, relp = data.get(key), data.get(f"{key}_relative")
            if p is None or Path(p).exists() or relp is None:
                return p
            moved = path.parent / relp
            return str(moved) if moved.exists() else p

        try:
            grid, params = data.get("grid", {}), data.get("parameters", {})
            return cls(song_path=locate("song"), library_path=locate("library"),
                       beats_per_bar=int(grid.get("beats_per_bar", 4)), first_downbeat=grid.get("first_downbeat"),
                       tempo_factor=float(grid.get("tempo_factor", 1.0)),
                       pins={int(k): str(v) for k, v in data.get("pins", {}).items()},
                       likes={int(k): list(v) for k, v in data.get("likes", {}).items()},
                       feedback={int(k): dict(v) for k, v in data.get("feedback", {}).items()},
                       beta=float(params.get("beta", DEFAULT_BETA)), rho=float(params.get("rho", DEFAULT_RHO)),
                       count=int(params.get("count", DEFAULT_COUNT)),
                       stretch_weight=float(params.get("stretch_weight", DEFAULT_STRETCH_WEIGHT)),
                       plan_ids=data.get("plan"), path=str(path))
        except (TypeError, ValueError, AttributeError) as exc:
            raise ProjectError(f"{path}: malformed project ({exc})") from None

    def missing_files(self) -> list[str]:
        """The song and library paths that do not exist (for a relink dialog)."""
        return [p for p in (self.song_path, self.library_path) if p is not None and not Path(p).exists()]


# -- undoable commands ----------------------------------------------------------------------------
@dataclass
class SetField:
    """Set document fields (``name -> value``); undo restores the old values. ``event`` tells the views."""

    values: dict
    event: str
    text: str = ""
    _old: dict = field(default_factory=dict)

    def do(self, project: Project) -> None:
        self._old = {k: _copy(getattr(project, k)) for k in self.values}
        for k, v in self.values.items():
            setattr(project, k, _copy(v))
        project.changed(self.event)

    def undo(self, project: Project) -> None:
        for k, v in self._old.items():
            setattr(project, k, v)
        project.changed(self.event)


def _copy(v):
    return {k: list(x) if isinstance(x, list) else x for k, x in v.items()} if isinstance(v, dict) else \
        list(v) if isinstance(v, list) else v


def set_pin(project: Project, bar: int, segment_id: str | None) -> SetField:
    pins = dict(project.pins)
    if segment_id is None:
        pins.pop(bar, None)
    else:
        project.library.index(segment_id)  # raises for an unknown id
        pins[bar] = segment_id
    return SetField({"pins": pins}, "pins", f"{'Pin' if segment_id else 'Unpin'} bar {bar}")


def clear_pins(project: Project) -> SetField:
    return SetField({"pins": {}}, "pins", "Clear all pins")


def toggle_like(project: Project, bar: int, segment_id: str) -> SetField:
    likes = _copy(project.likes)
    current = likes.get(bar, [])
    likes[bar] = [i for i in current if i != segment_id] if segment_id in current else current + [segment_id]
    return SetField({"likes": likes}, "likes", f"Like {segment_id}")


def set_grid(project: Project, beats_per_bar: int | None = None, first_downbeat: float | None = None,
             tempo_factor: float | None = None) -> SetField:
    values = {k: v for k, v in (("beats_per_bar", beats_per_bar), ("first_downbeat", first_downbeat),
                                ("tempo_factor", tempo_factor)) if v is not None}
    return SetField(values, "grid", "Correct the beat grid")


def set_parameters(project: Project, **values) -> SetField:
    unknown = set(values) - {"beta", "rho", "count", "stretch_weight"}
    if unknown:
        raise ProjectError(f"unknown parameters {sorted(unknown)}")
    return SetField(values, "parameters", "Change " + ", ".join(values))


class History:
    """A linear undo/redo stack of commands (the GUI mirrors it in a QUndoStack)."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self.done: list = []
        self.undone: list = []

    def push(self, command) -> None:
        command.do(self.project)
        self.done.append(command)
        self.undone.clear()

    def undo(self) -> bool:
        return self._move(self.done, self.undone, lambda c: c.undo(self.project))

    def redo(self) -> bool:
        return self._move(self.undone, self.done, lambda c: c.do(self.project))

    @staticmethod
    def _move(source: list, target: list, apply) -> bool:
        if not source:
            return False
        command = source.pop()
        apply(command)
        target.append(command)
        return True
