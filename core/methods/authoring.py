"""The authoring fill (eq. 5-9): one segment per bar, exact shortest path, pins kept.

The costs and the dynamic programme live in ``core.fill``; this module puts
them behind the method interface. The fill's derived data (cost matrices,
solved runs between pins) is kept between calls for the same song, library and
filter, so a pin change re-solves only the runs beside it.
"""
from __future__ import annotations

import numpy as np

from ..connect import connect_cost_matrix
from ..fill import DEFAULT_BETA, DEFAULT_REPEAT_RUN, DEFAULT_REPEAT_WINDOW, DEFAULT_STRETCH_WEIGHT, Filler
from ..transitions import library_graph
from ..music.climax import bar_means
from ..plan import Placement, Plan
from .base import Method, Parameter, Request


class Authoring(Method):
    name = "authoring"
    title = "Authoring (exact fill)"
    summary = ("Fills every unpinned bar by an exact shortest path over pose/movement connection "
               "and climax matching (the relevance-feedback authoring system).")
    PARAMETERS = (
        Parameter("beta", DEFAULT_BETA, "weight of connection against music matching", low=0.0, high=1.0),
        Parameter("stretch_weight", DEFAULT_STRETCH_WEIGHT, "cost per octave of time stretch", low=0.0),
        Parameter("repeat_window", DEFAULT_REPEAT_WINDOW, "no segment twice within this many bars (1: only "
                  "not in two consecutive bars)", low=1),
        Parameter("repeat_run", DEFAULT_REPEAT_RUN, "no run of this many consecutive source bars played twice "
                  "(0: allowed)", low=0),
        Parameter("seed", 0, "breaks exact cost ties (0: none)", low=0),
    )

    def __init__(self, **params) -> None:
        super().__init__(**params)
        self._filler: Filler | None = None
        self._key: tuple | None = None

    @staticmethod
    def _key_of(request: Request) -> tuple:
        allowed = None if request.allowed is None else np.asarray(request.allowed, bool).tobytes()
        return id(request.song), id(request.library), allowed

    def filler(self, request: Request) -> Filler:
        key = self._key_of(request)
        if self._filler is None or self._key != key:
            allowed = None if request.allowed is None else np.asarray(request.allowed, bool)
            song, lib = request.song, request.library
            bars = song.grid.bars
            filler = Filler(lib, song.bar_climax, bars[:, 1] - bars[:, 0], self.params["beta"],
                            self.params["stretch_weight"], library_graph(lib), allowed,
                            self.params["repeat_window"], self.params["repeat_run"])
            if self.params["seed"]:
                # exact ties are broken by a perturbation far below any real cost difference
                rng = np.random.default_rng(self.params["seed"])
                filler.node += rng.random(filler.node.shape).astype(np.float32) * 1e-6
            self._filler, self._key = filler, key
        return self._filler

    def generate(self, request: Request) -> Plan:
        return self.plan_of_segments(request, self.filler(request).solve(request.pinned_bars()).segments,
                                     set(request.pinned_bars()))

    def prepare_edits(self, request: Request, should_stop=lambda: False) -> None:
        """The fill's bounds from both ends of every run between the pins (``Filler.prepare``), so
        that the next move of any one pin re-solves with no chain of lower-bound rows."""
        if self._filler is not None and self._key == self._key_of(request):
            self._filler.prepare(request.pinned_bars(), should_stop)

    def plan_of_segments(self, request: Request, segments: np.ndarray, pinned: set[int]) -> Plan:
        """The plan (and its costs) of one given segment per bar."""
        fill = self.filler(request).plan_of(np.asarray(segments), pinned)
        bars = request.bars
        placements = [request.library.segment_placement(c.segment, *bars[c.bar], pinned=c.pinned,
                                                        cost={"connect": c.connect, "music": c.music,
                                                              "stretch": c.stretch})
                      for c in fill.choices]
        return self.plan(placements, fill.total_cost, bar_based=True)

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        lib, f = request.library, request.library.features
        song = request.song
        climax = bar_means(song.features.climax, song.features.frame_times, np.array([[start, end]]))[0]
        factor = (end - start) / f.duration
        music = np.abs(climax - f.climax)
        stretch = np.abs(np.log2(factor))
        cost = (1 - self.params["beta"]) * music + self.params["stretch_weight"] * stretch
        connect = np.zeros(len(lib))
        if previous is not None:
            connect = previous_connect(request, previous)
            cost = cost + self.params["beta"] * connect
        ok = (factor >= 0.5) & (factor <= 2.0) & request.allowed_mask()
        if previous is not None and previous.segment is not None:
            ok[lib.index(previous.segment)] = False
        cost = np.where(ok, cost, np.inf)
        m = int(np.argmin(cost))
        return lib.segment_placement(m, start, end, cost={"connect": float(connect[m]), "music": float(music[m]),
                                                          "stretch": float(stretch[m])})


def previous_connect(request: Request, previous: Placement) -> np.ndarray:
    """C_connect [M] from the end of ``previous`` to the start of every library segment."""
    lib = request.library
    if previous.segment is not None:
        return library_graph(lib).row(lib.index(previous.segment)).astype(float)
    d = lib.dance_index(previous.dance, previous.mirrored)
    exit_dir, exit_rate = lib.pose_features([d], [previous.source_end - 1.0 / lib.fps], "exit")
    f = lib.features
    return connect_cost_matrix(exit_dir, exit_rate, f.entry_dir, f.entry_rate)[0].astype(float)
