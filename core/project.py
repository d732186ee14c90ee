"""The Project document: what the user edits, its file format, and undoable commands.

The document knows nothing of Qt. Views subscribe with ``project.subscribe(fn)``
and are called with an event name ("pins", "likes", "grid", "parameters",
"plan", "feedback", "song", "library") after every change. Every user edit is a
Command pushed on ``project.history``, so it can be undone and redone. The
command line and the studio make dances through the same ``Project``.

File format (``.choreo``, JSON), version 2: ``{"format": "choreo-project",
"version": 2, "song": path, "library": path or null (the demo), "grid":
{"beats_per_bar", "first_downbeat" (s or null), "tempo_factor", "bpm" (a tempo
hint or null)}, "pins": {bar: segment id}, "likes": {bar: [ids]}, "feedback":
{bar: {"round", "shown": [ids]}}, "search": {"rho", "count"}, "method": name,
"method_parameters": {method: {name: value}}, "tags": {key: value}, "plan":
the plan JSON of ``core.plan`` or null}``. Paths are stored as given and, for
relinking, also relative to the project file. Version 1 files load: their
``parameters`` become the search settings and the authoring method's
parameters, their plan of one segment id per bar becomes placements.
Pins are bars in the document (the studio's unit); methods receive them as
spans of the song (``core.plan.Pin``).
"""
from __future__ import annotations

import copy
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from . import checks
from .checks import FieldError
from .errors import ChoreoError
from .fileio import atomic_write_text
from .library import Library, open_library, tag_mask
from .methods import DEFAULT_METHOD, METHODS, Method, Request, make_method, method_class
from .music.analysis import SongAnalysis, analyze_song
from .music.grid import strongest_phase
from .motion.skeleton import Motion
from .plan import Pin, Placement, Plan, PlanError
from .search import DEFAULT_COUNT, DEFAULT_RHO, MAX_COUNT, MIN_COUNT, SearchResult, search_round
from .stitch import Stitched

if TYPE_CHECKING:
    from .generation import Generated, GenerationJob

FORMAT = "choreo-project"
VERSION = 2
log = logging.getLogger("choreo")


NO_LIBRARY = ""  # ``Project.library_path`` of a project whose library field could not be read


class ProjectError(ChoreoError):
    pass


@dataclass(frozen=True)
class StitchedDance:
    """A plan stitched on the song (``core.stitch.Stitched``: the dance, its seam frames and joint
    positions, and what the next stitch reuses)."""

    plan: Plan
    stitched: Stitched

    @property
    def motion(self) -> Motion:
        return self.stitched.motion

    @property
    def seams(self) -> np.ndarray:
        return self.stitched.seams

    @property
    def positions(self) -> np.ndarray:
        return self.stitched.positions


@dataclass
class Project:
    song_path: str
    library_path: str | None = None
    beats_per_bar: int | None = None  # None: the meter detected from the song
    first_downbeat: float | None = None
    tempo_factor: float = 1.0
    bpm: float | None = None
    pins: dict[int, str] = field(default_factory=dict)
    likes: dict[int, list[str]] = field(default_factory=dict)
    feedback: dict[int, dict] = field(default_factory=dict)
    rho: float = DEFAULT_RHO
    count: int = DEFAULT_COUNT
    method: str = DEFAULT_METHOD
    method_parameters: dict[str, dict] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)
    saved_plan: dict | list | None = None
    path: str | None = None
    load_warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.history = History(self)
        self._listeners: list[Callable[[str], None]] = []
        self._raw_song: SongAnalysis | None = None
        self._song: SongAnalysis | None = None
        self._song_key: tuple | None = None
        self._library: Library | None = None
        self._methods: dict[str, Method] = {}
        self.plan: Plan | None = None
        self._dance: StitchedDance | None = None
        self._quality: tuple[StitchedDance, dict] | None = None  # the report of that dance
        self._last_stitched: Stitched | None = None  # of any plan, for the next stitch to reuse
        self._assembled: tuple | None = None  # (plan, fps, song, library, (motion, seams)) of ``dance(fps)``

    # -- observation ---------------------------------------------------------------------------
    def subscribe(self, fn: Callable[[str], None]) -> None:
        self._listeners.append(fn)

    def unsubscribe(self, fn: Callable[[str], None]) -> None:
        self._listeners = [f for f in self._listeners if f != fn]

    def changed(self, event: str) -> None:
        """Drop what ``event`` made stale, then tell the views."""
        if event in ("parameters", "library"):
            self._methods.clear()
        if event == "song":
            self._raw_song = self._song = None
        if event == "library":
            self._library = None
        if event in ("song", "library", "grid"):
            self._last_stitched = None  # a dance of another song or library: nothing to reuse
        self._notify(event)

    def _notify(self, event: str) -> None:
        for fn in list(self._listeners):
            fn(event)

    # -- derived data ----------------------------------------------------------------------------
    @property
    def library(self) -> Library:
        if self._library is None:
            if self.library_path == NO_LIBRARY:
                raise ProjectError(f"{self.path}: no library chosen (its field 'library' could not be read)")
            if self.library_path is None:
                from resources.demo import demo_library_path
                self._library = open_library(demo_library_path())
            else:
                self._library = open_library(self.library_path)
        return self._library

    @library.setter
    def library(self, lib: Library) -> None:
        """The library of ``library_path`` (or the demo), already opened by the caller."""
        self._library = lib

    @property
    def song(self) -> SongAnalysis:
        """The song on the document's grid (its meter, first downbeat and tempo corrections)."""
        key = (self.beats_per_bar, self.first_downbeat, self.tempo_factor)
        if self._song is None or self._song_key != key:
            if self._raw_song is None:
                self._raw_song = analyze_song(self.song_path, self.beats_per_bar, bpm=self.bpm)
            grid = self._raw_song.grid
            if self.beats_per_bar is not None and self.beats_per_bar != grid.beats_per_bar:
                # another meter has its own accented phase
                grid = grid.with_meter(self.beats_per_bar,
                                       strongest_phase(self._raw_song.features.beat_accent, self.beats_per_bar))
            if self.first_downbeat is not None:
                beats = grid.beats
                if not beats[0] - 1.0 <= self.first_downbeat <= beats[-1]:
                    raise ProjectError(f"field 'grid.first_downbeat': {self.first_downbeat:g} s is not within the "
                                       f"song's beats ({beats[0]:.2f}-{beats[-1]:.2f} s)")
                grid = grid.with_meter(first_downbeat=int(np.argmin(np.abs(beats - self.first_downbeat))))
            if self.tempo_factor != 1.0:
                grid = grid.scaled_tempo(self.tempo_factor)
            self._song, self._song_key = self._raw_song.regrid(grid), key
        return self._song

    def parameters_of(self, method: str | None = None) -> dict:
        """The parameters of ``method`` (default: the current one), defaults filled in."""
        name = method or self.method
        return {p.name: self.method_parameters.get(name, {}).get(p.name, p.default)
                for p in method_class(name).PARAMETERS}

    def method_object(self, name: str | None = None) -> Method:
        """The generation method with the document's parameters (kept, with what it caches)."""
        name = name or self.method
        if name not in self._methods:
            self._methods[name] = make_method(name, self.method_parameters.get(name, {}))
        return self._methods[name]

    def request(self) -> Request:
        """What the method is asked: the song, the library, the pins as spans, the tag filter."""
        song, lib = self.song, self.library
        bars = song.grid.bars
        pins = [Pin(float(bars[q, 0]), float(bars[q, 1]), seg) for q, seg in sorted(self.pins.items())
                if q < song.n_bars]
        return Request(song, lib, pins, tag_mask(lib, self.tags) if self.tags else None)

    def outside_song(self) -> list[str]:
        """A warning for each bar the document's pins, likes and feedback name past the song's last
        bar (``drop_outside_song`` drops them); needs the song's analysis."""
        n = self.song.n_bars
        return [f"field '{name}.{q}': the song has bars 0-{n - 1}, so bar {q} is dropped"
                for name in ("pins", "likes", "feedback") for q in sorted(getattr(self, name)) if q >= n]

    def drop_outside_song(self) -> None:
        n = self.song.n_bars
        for name in ("pins", "likes", "feedback"):
            setattr(self, name, {q: v for q, v in getattr(self, name).items() if q < n})

    @property
    def song_analysed(self) -> bool:
        """Whether the song's analysis is at hand (``song`` then costs nothing)."""
        return self._raw_song is not None

    # -- operations ----------------------------------------------------------------------------------
    def generation_job(self) -> "GenerationJob":
        """What a Generate computes with the document as it is now (``core.generation``); safe to
        run in a worker thread, it changes nothing on the document until ``adopt``."""
        from .generation import GenerationJob
        return GenerationJob(self)

    def generate(self, progress=None) -> Plan:
        """Make the dance with the current method, every pin kept; the plan is kept on the document."""
        return self.adopt(self.generation_job().run(progress))

    def adopt(self, generated: "Generated") -> Plan:
        """Make a ``GenerationJob``'s result the document's dance."""
        return self.set_plan(generated.plan, generated.dance)

    def set_plan(self, plan: Plan, dance: "StitchedDance | None" = None) -> Plan:
        """Adopt ``plan``, with its ``stitch_plan`` result when one was made (e.g. in a worker)."""
        self.plan = plan
        self.saved_plan = None
        self._dance = dance if dance is not None and dance.plan is plan else None
        self._quality = None
        if self._dance is not None:
            self._last_stitched = self._dance.stitched
        self.changed("plan")
        return plan

    def stitch_plan(self, plan: Plan) -> "StitchedDance":
        """``plan`` stitched on the song, with its joint positions, without changing the document
        (safe in a worker thread while the document is not edited); only the bars that differ
        from the last stitched plan are stitched again (``core.stitch.stitch``)."""
        from .stitch import stitch
        last = self._last_stitched
        return StitchedDance(plan, stitch(self.library, plan, duration=self.song.features.duration, previous=last))

    def dance(self, fps: float | None = None):
        """(Motion, seam frames) of the current plan stitched on the song, or None without a plan."""
        if self.plan is None:
            return None
        if fps is not None:  # made once for a plan and rate (the BVH export and its report both read it)
            made = self._assembled
            if made is None or made[0] is not self.plan or made[1] != fps or made[2] is not self.song \
                    or made[3] is not self.library:
                from .stitch import assemble
                dance = assemble(self.library, self.plan, fps=fps, duration=self.song.features.duration)
                made = self._assembled = (self.plan, fps, self.song, self.library, dance)
            return made[4]
        return self.stitched().motion, self.stitched().seams

    def stitched(self) -> "StitchedDance | None":
        """The current plan's ``stitch_plan``, made once."""
        if self.plan is None:
            return None
        if self._dance is None:
            self._dance = self.stitch_plan(self.plan)
            self._last_stitched = self._dance.stitched
        return self._dance

    def quality_report(self, fps: float | None = None) -> dict:
        """The quality metrics of the current dance (``core.quality``), with the foot-skating
        baselines; made once per dance at the plan's own frame rate."""
        if fps is not None:
            return self._quality_of(*self.dance(fps))
        dance = self.stitched()
        if self._quality is None or self._quality[0] is not dance:
            self._quality = (dance, self.dance_quality(dance))
        return self._quality[1]

    def dance_quality(self, dance: StitchedDance) -> dict:
        """``quality_report`` of a ``stitch_plan`` result, without changing the document (safe in
        a worker thread while the document is not edited)."""
        return self._quality_of(dance.motion, dance.seams, dance.plan)

    def _quality_of(self, motion: Motion, seams: np.ndarray, plan: Plan | None = None) -> dict:
        from .quality import dance_report
        return dance_report(self.library, plan or self.plan, motion, seams, self.song.grid.beats,
                            self.song.features.duration)

    def bar_placement(self, bar: int) -> Placement | None:
        """The placement that dances the middle of ``bar``."""
        if self.plan is None:
            return None
        a, b = self.song.grid.bars[bar]
        return self.plan.placements[self.plan.index_at(0.5 * (a + b))]

    def restore_plan(self) -> Plan | None:
        """The saved plan on the current song and library, or None when it no longer fits them."""
        saved = self.saved_plan
        if not saved:
            return None
        bars = self.song.grid.bars
        if isinstance(saved, list):  # version 1: one segment id per bar
            if len(saved) != len(bars):
                return None
            lib = self.library
            try:
                segments = np.array([lib.index(i) for i in saved])
                plan = self.method_object("authoring").plan_of_segments(self.request(), segments, set(self.pins))
            except ChoreoError:
                return None
        else:
            try:
                plan = Plan.from_json(saved)
                self._check_plan(plan)
            except ChoreoError:
                return None
        self.plan, self._dance, self._quality = plan, None, None
        return plan

    def _check_plan(self, plan: Plan) -> None:
        bars, lib = self.song.grid.bars, self.library
        if abs(plan.start - bars[0, 0]) > 1e-3 or abs(plan.end - bars[-1, 1]) > 1e-3:
            raise PlanError("the plan does not span the song's bars")
        for i, p in enumerate(plan.placements):
            d = lib.dances[lib.dance_index(p.dance, p.mirrored)]
            if p.source_end > d.motion.duration + 1e-3:
                raise PlanError(f"placement {i}: source_end {p.source_end} is past the end of {p.dance}")
            if p.segment is not None:
                lib.index(p.segment)

    def use_library(self, lib: Library, path: str) -> int:
        """Dance with another library (imported from ``path``). Pins, likes and feedback rounds
        naming segments the new library lacks are dropped (they would break Generate and the
        search); returns how many of those references went."""
        known = lambda i: i in lib._by_id
        dropped = sum(not known(s) for s in self.pins.values()) + \
            sum(not known(i) for ids in self.likes.values() for i in ids)
        self.pins = {q: s for q, s in self.pins.items() if known(s)}
        self.likes = {q: kept for q, ids in self.likes.items() if (kept := [i for i in ids if known(i)])}
        self.feedback = {q: state for q, state in self.feedback.items() if all(known(i) for i in state["shown"])}
        self.library_path, self.saved_plan, self.plan = path, None, None
        self._library, self._methods = lib, {}
        self._notify("library")
        return dropped

    def search(self, bar: int) -> SearchResult:
        """The next feedback round of ``bar`` with its current likes; records what it showed."""
        result = self.next_round(bar)
        self.record_round(bar, result)
        return result

    def next_round(self, bar: int) -> SearchResult:
        """The next feedback round of ``bar`` with its current likes, the document unchanged (safe
        in a worker while the document is not edited; ``record_round`` then records it).

        The current method says where the round starts from (its relevance and
        admissible segments): loudness for the authoring fill, the nearest music
        cluster for music similarity."""
        lib = self.library
        state = self.feedback.get(bar, {"round": 0, "shown": []})
        shown = [lib.index(i) for i in state["shown"]]
        liked = [lib.index(i) for i in self.likes.get(bar, [])]
        rel, allowed = self.method_object().candidates(self.request(), bar)
        return search_round(lib, rel, shown, liked, state["round"], self.count, self.rho, allowed)

    def record_round(self, bar: int, result: SearchResult) -> None:
        """``result`` (``next_round`` of ``bar``) was shown: the bar's next round follows it."""
        state = self.feedback.setdefault(bar, {"round": 0, "shown": []})
        state["shown"] = state["shown"] + [self.library.segments[m].id for m in result.candidates]
        state["round"] += 1
        self.changed("feedback")

    def preview(self, bar: int, segment_id: str) -> tuple:
        """(skeleton, joint positions [T, J, 3], fps) of a library segment resized to ``bar``, its
        first frame over the origin: what a candidate's preview shows."""
        from .motion.kinematics import joint_positions, resample
        lib = self.library
        a, b = self.song.grid.bars[bar]
        clip = lib.clip(lib.index(segment_id))
        times = np.arange(int((b - a) * lib.fps)) / lib.fps * clip.duration / (b - a)
        pos = joint_positions(resample(clip, times))
        pos -= pos[:1, :1] * [1, 0, 1]
        return lib.skeleton, pos, lib.fps

    def ready_next_round(self, result: SearchResult) -> None:
        """Compute now what the next feedback round of the bar reads of these candidates (their
        shape distances, kept by the library), e.g. in a worker while the user looks at them."""
        if result.candidates:
            self.library.least_shape_distance(result.candidates)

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

        plan = self.plan.to_json() if self.plan is not None else self.saved_plan
        return {"format": FORMAT, "version": VERSION,
                "song": str(self.song_path), "song_relative": rel(self.song_path),
                "library": self.library_path, "library_relative": rel(self.library_path),
                "grid": {"beats_per_bar": self.beats_per_bar, "first_downbeat": self.first_downbeat,
                         "tempo_factor": self.tempo_factor, "bpm": self.bpm},
                "pins": {str(k): v for k, v in sorted(self.pins.items())},
                "likes": {str(k): v for k, v in sorted(self.likes.items())},
                "feedback": {str(k): v for k, v in sorted(self.feedback.items())},
                "search": {"rho": self.rho, "count": self.count},
                "method": self.method, "method_parameters": copy.deepcopy(self.method_parameters),
                "tags": dict(self.tags), "plan": plan}

    def save(self, path: str | os.PathLike | None = None) -> None:
        """Write the project as JSON, atomically."""
        if path is not None:
            self.path = str(path)
        if self.path is None:
            raise ProjectError("the project has no file name yet")
        atomic_write_text(self.path, json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Project":
        """Read a project file.

        Unreadable or non-JSON text, another format or a newer version, and a
        missing song are errors (ProjectError naming the file). Any other bad
        field is dropped with a warning naming it (``project.load_warnings``, and
        the ``choreo`` logger), and the rest loads.
        """
        path = Path(path)
        try:
            data = json.loads(path.read_bytes().decode("utf-8"))
        except OSError as exc:
            raise ProjectError(f"{path}: cannot read project ({exc.strerror or exc})") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ProjectError(f"{path}: not a project file, its text is not JSON ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ProjectError(f"{path}: not a Choreo Studio project")
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= VERSION:
            raise ProjectError(f"{path}: project version {version!r} is not one this Choreo Studio reads "
                               f"(1-{VERSION})")
        if not isinstance(data.get("song"), str) or not data["song"]:
            raise ProjectError(f"{path}: field 'song' must name the song file")

        def locate(key: str) -> str | None:
            p, relp = data.get(key), data.get(f"{key}_relative")
            if not isinstance(p, str) or Path(p).exists() or not isinstance(relp, str):
                return p if isinstance(p, str) else None
            moved = path.parent / relp
            return str(moved) if moved.exists() else p

        project = cls(song_path=locate("song"), library_path=locate("library"), path=str(path))
        if data.get("library") is not None and not isinstance(data["library"], str):
            # not silently another library: none, until the user says which
            project.library_path = NO_LIBRARY
            _dropped(project, "library", f"{data['library']!r} is not the path of a library; choose its library")
        for name, read in _FIELD_READERS:
            try:
                read(project, data, version)
            except (ChoreoError, TypeError, ValueError, AttributeError, KeyError) as exc:
                _dropped(project, name, str(exc))
        return project

    def missing_files(self) -> list[str]:
        """The song and library paths that do not exist (for a relink dialog); ``NO_LIBRARY`` when
        the project names no usable library."""
        return [p for p in (self.song_path, self.library_path)
                if p is not None and (p == NO_LIBRARY or not Path(p).exists())]


# -- reading a project file field by field --------------------------------------------------------
def _read_grid(project: Project, data: dict, version: int) -> None:
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise FieldError("must be an object")
    if grid.get("beats_per_bar") is not None:
        project.beats_per_bar = checks.integer(grid["beats_per_bar"], "beats_per_bar", *checks.BEATS_PER_BAR)
    if grid.get("first_downbeat") is not None:
        project.first_downbeat = checks.number(grid["first_downbeat"], "first_downbeat", 0.0)
    project.tempo_factor = checks.number(grid.get("tempo_factor", 1.0), "tempo_factor", *checks.TEMPO_FACTOR)
    if grid.get("bpm") is not None:
        project.bpm = checks.number(grid["bpm"], "bpm", *checks.BPM)


def _bar_map(value, field: str) -> dict:
    if not isinstance(value, dict):
        raise FieldError(f"field '{field}' must be an object of bar numbers")
    out = {}
    for k, v in value.items():
        if not str(k).isdigit():
            raise FieldError(f"field '{field}': '{k}' is not a bar number")
        out[int(k)] = v
    return out


def _read_pins(project: Project, data: dict, version: int) -> None:
    pins = _bar_map(data.get("pins", {}), "pins")
    if not all(isinstance(v, str) for v in pins.values()):
        raise FieldError("every pin must be a segment id")
    project.pins = pins


def _read_likes(project: Project, data: dict, version: int) -> None:
    project.likes = {q: checks.string_list(v, f"likes.{q}") for q, v in _bar_map(data.get("likes", {}), "likes").items()}


def _read_feedback(project: Project, data: dict, version: int) -> None:
    out = {}
    for q, state in _bar_map(data.get("feedback", {}), "feedback").items():
        if not isinstance(state, dict):
            raise FieldError(f"field 'feedback.{q}' must be an object")
        out[q] = {"round": checks.integer(state.get("round", 0), f"feedback.{q}.round", 0),
                  "shown": checks.string_list(state.get("shown", []), f"feedback.{q}.shown")}
    project.feedback = out


def _read_search(project: Project, data: dict, version: int) -> None:
    search = data.get("parameters" if version < 2 else "search", {})
    if not isinstance(search, dict):
        raise FieldError("must be an object")
    project.rho = checks.number(search.get("rho", DEFAULT_RHO), "rho", 0.0, 1.0)
    project.count = checks.integer(search.get("count", DEFAULT_COUNT), "count", MIN_COUNT, MAX_COUNT)


def _read_method(project: Project, data: dict, version: int) -> None:
    if version >= 2:
        name = data.get("method", DEFAULT_METHOD)
        method_class(str(name))
        project.method = str(name)


def _read_method_parameters(project: Project, data: dict, version: int) -> None:
    if version < 2:
        params = data.get("parameters", {})
        values = {"authoring": {k: params[k] for k in ("beta", "stretch_weight") if k in params}}
    else:
        values = data.get("method_parameters", {})
    if not isinstance(values, dict):
        raise FieldError("must be an object of methods")
    kept = {}
    for name, params in values.items():
        if name not in METHODS or not isinstance(params, dict):
            _dropped(project, f"method_parameters.{name}", "not a known method with an object of parameters")
            continue
        spec = {p.name: p for p in METHODS[name].PARAMETERS}
        kept[name] = {}
        for key, value in params.items():
            try:
                kept[name][key] = spec[key].check(value, name)
            except KeyError:
                _dropped(project, f"method_parameters.{name}.{key}", "the method has no such parameter")
            except ChoreoError as exc:
                _dropped(project, f"method_parameters.{name}.{key}", str(exc))
    project.method_parameters = kept


def _dropped(project: Project, field: str, why: str) -> None:
    message = f"{project.path}: field '{field}' dropped: {why}"
    project.load_warnings.append(message)
    log.warning("%s", message)


def _read_tags(project: Project, data: dict, version: int) -> None:
    project.tags = checks.string_map(data.get("tags", {}), "tags")


def _read_plan(project: Project, data: dict, version: int) -> None:
    plan = data.get("plan")
    if isinstance(plan, dict):
        Plan.from_json(plan, "plan")
    elif plan is not None and not (isinstance(plan, list) and all(isinstance(i, str) for i in plan)):
        raise FieldError("must be a plan object, a list of segment ids, or null")
    project.saved_plan = plan


_FIELD_READERS = [("grid", _read_grid), ("pins", _read_pins), ("likes", _read_likes), ("feedback", _read_feedback),
                  ("search", _read_search), ("method", _read_method),
                  ("method_parameters", _read_method_parameters), ("tags", _read_tags), ("plan", _read_plan)]


# -- undoable commands ----------------------------------------------------------------------------
@dataclass
class SetField:
    """Set document fields (``name -> value``); undo restores the old values. ``event`` tells the views."""

    values: dict
    event: str
    text: str = ""
    _old: dict = field(default_factory=dict)

    def do(self, project: Project) -> None:
        self._old = {k: copy.deepcopy(getattr(project, k)) for k in self.values}
        for k, v in self.values.items():
            setattr(project, k, copy.deepcopy(v))
        project.changed(self.event)

    def undo(self, project: Project) -> None:
        for k, v in self._old.items():
            setattr(project, k, v)
        project.changed(self.event)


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
    likes = copy.deepcopy(project.likes)
    current = likes.get(bar, [])
    likes[bar] = [i for i in current if i != segment_id] if segment_id in current else current + [segment_id]
    return SetField({"likes": likes}, "likes", f"Like {segment_id}")


def set_grid(project: Project, beats_per_bar: int | None = None, first_downbeat: float | None = None,
             tempo_factor: float | None = None) -> SetField:
    values = {k: v for k, v in (("beats_per_bar", beats_per_bar), ("first_downbeat", first_downbeat),
                                ("tempo_factor", tempo_factor)) if v is not None}
    # feedback rounds were on the old bars: every bar's next search is its first again
    return SetField({**values, "feedback": {}}, "grid", "Correct the beat grid")


SEARCH_PARAMETERS = ("rho", "count")


def set_parameters(project: Project, **values) -> SetField:
    """Change search settings (rho, count) and parameters of the current method, checked."""
    own = {p.name: p for p in method_class(project.method).PARAMETERS}
    unknown = set(values) - set(own) - set(SEARCH_PARAMETERS)
    if unknown:
        raise ProjectError(f"unknown parameters {sorted(unknown)} for method {project.method}")
    fields = {k: v for k, v in values.items() if k in SEARCH_PARAMETERS}
    mine = {k: own[k].check(v, project.method) for k, v in values.items() if k in own}
    if mine:
        params = copy.deepcopy(project.method_parameters)
        params.setdefault(project.method, {}).update(mine)
        fields["method_parameters"] = params
    return SetField(fields, "parameters", "Change " + ", ".join(values))


def set_method(project: Project, name: str) -> SetField:
    """Choose the generation method (its parameters are kept per method)."""
    make_method(name, project.method_parameters.get(name, {}))
    # a round starts from the method's relevance: the rounds made with another start again
    return SetField({"method": name, "feedback": {}}, "parameters", f"Use method {name}")


def set_tags(project: Project, tags: dict[str, str]) -> SetField:
    """Restrict search and generation to dances with these tags (empty: every dance)."""
    if tags:
        tag_mask(project.library, tags)  # raises when no dance has them
    # the rounds searched other dances: they start again
    return SetField({"tags": dict(tags), "feedback": {}}, "parameters",
                    "Filter dances by tag" if tags else "Clear the tag filter")


UNDO_LIMIT = 500


class History:
    """A linear undo/redo stack of commands (the GUI mirrors it in a QUndoStack); it keeps the
    last ``UNDO_LIMIT`` steps, so a long session stays bounded."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self.done: list = []
        self.undone: list = []

    def push(self, command) -> None:
        command.do(self.project)
        self.done.append(command)
        del self.done[:-UNDO_LIMIT]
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
