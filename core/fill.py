"""The automatic fill: an exact shortest path through the bar-layered graph (eq. 5-9).

    C(A, B)   = beta C_connect(A, B) + (1 - beta) C_music(q, B) + lambda C_stretch(q, B)
    C_music   = |A'_s(q) - A'_s(q^B)|

with C_connect the join cost of ``core.connect``.

C_stretch = |log2(bar duration / segment duration)|; a segment whose stretch
factor falls outside [STRETCH_MIN, STRETCH_MAX] cannot fill the bar (a pinned
segment always can: the user's choice wins). The same segment never fills two
consecutive bars; other repetition is left to the costs.

The graph has one layer per bar; a path's cost is the sum of its node terms
(music, stretch) and edge terms (connect). Pinned bars have one node. The
shortest path is found by dynamic programming over the layers, which is exactly
Dijkstra on this acyclic graph; each layer's step runs over the library's sparse
transition graph with a bound that proves it exact (``core.transitions``), so
no M x M array is formed. Pins cut the song into independent runs of free
bars; each run's solution is cached, so changing one pin re-solves only the
runs beside it.

Where the layer step's bounds prove little (joins all about as good as one
another, as in real capture) a run is bounded instead (``RunTables``): the cost
of a feasible path is a threshold, lower bounds on the rest of the run say which
segments a path under it can pass through at each bar, and only those are
computed exactly. Paths under the threshold, the optimum among them, keep their
exact cost; the dense programme's optimum is found either way. Bounded rows hold only
for their run, but the bound rows made from a run's end hold for any run with that end:
those are kept, and a run is bounded toward the end whose bounds are kept (after a new
pin, the run on its far side has them all).
"""
from __future__ import annotations

import heapq
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import LibraryError
from .library import Library
from .transitions import WORK_PER_STEP, ExactJoinsDeferred, LayerRelaxer, TransitionGraph, library_graph

STRETCH_MIN, STRETCH_MAX = 0.5, 2.0
DEFAULT_BETA = 0.5
DEFAULT_STRETCH_WEIGHT = 0.2
MEND_CANDIDATES = 64  # the cheapest segments a mended bar tries, in order, for one that breaks no rule
MEND_SORTED = 16 * MEND_CANDIDATES  # of those by bound, sorted before the rest is (nearly always enough)
RUN_CACHE = 64  # solved runs kept (least recently used dropped), so a long session stays bounded
KEPT_ROWS_BYTES = 256 << 20  # dynamic-programme rows kept across solves (least recently used dropped)
DEFAULT_REPEAT_WINDOW = 8  # no segment twice within this many bars
DEFAULT_REPEAT_RUN = 3  # no run of this many consecutive source bars played twice
# the exact search under the repetition rule may spend about this much work, in the units of
# ``LayerRelaxer.work`` (about 0.1 s on this machine at any library size)
REPEAT_SEARCH_WORK = 4e7
# a bounded run's threshold: a feasible path's cost and this share of it, so that the repetition
# search's branches (second-best paths) are mostly found exact under it too
BOUND_MARGIN = 1e-4
# the margin where the optimum is known from exact rows of the run's other end (a run beside a
# moved pin, after the idle preparation): the rows are bounded by exact costs of the rest, so a
# wider margin admits few more segments, and spares the search most of its widening
KNOWN_BOUND_MARGIN = 1e-3
# the exact rows the idle preparation may make (``Filler.prepare``), in the units of
# ``LayerRelaxer.work``: about 3 s on this machine in all, enough for every run of a 90-bar song
# over a real-capture library of 2,250 segments; and no row whose exact joins cost more than
# about 0.1 s, so that a generate asked for meanwhile waits no longer (a row of a library of
# 20,000 segments whose joins are all about as good takes seconds: each end gives up its first)
PREPARE_WORK = 1.2e9
PREPARE_ROW_JOIN_WORK = 4e7
BOUND_AFTER_STEPS = 1  # layer steps measured before the filler decides whether bounding pays


def stretch_factors(bar_durations: np.ndarray, segment_durations: np.ndarray) -> np.ndarray:
    """[K, M] time-stretch factor of segment m resized to bar q."""
    return np.asarray(bar_durations)[:, None] / np.asarray(segment_durations)[None, :]


def fits_stretch(factor: np.ndarray) -> np.ndarray:
    return (factor >= STRETCH_MIN) & (factor <= STRETCH_MAX)


@dataclass(frozen=True)
class BarChoice:
    """The fill's choice for one bar and its cost terms."""

    bar: int
    segment: int
    segment_id: str
    pinned: bool
    connect: float
    music: float
    stretch: float
    stretch_factor: float


@dataclass(frozen=True)
class Fill:
    """One segment per bar with the objective it reaches."""

    choices: list[BarChoice]
    total_cost: float
    mended: int = 0  # bars changed by ``Filler._mend`` once the search budget ran out (0: the optimum)

    @property
    def segments(self) -> np.ndarray:
        return np.array([c.segment for c in self.choices])


@dataclass
class Filler:
    """The fill of one song from one library, with its costs computed once.

    Parameters
    ----------
    bar_climax : [K] A'_s of each bar of the song
    bar_durations : [K] seconds
    graph : the library's sparse transition graph (``core.transitions``); the
        library's own (cached) when not given: the costly part, reused across songs
    allowed : [M] bool, segments that may fill free bars (e.g. a tag filter); pins are exempt
    repeat_window, repeat_run : the repetition rule (see ``repetition_violation``); 0 switches a part off
    bounded : whether runs are solved with bounded tables (``RunTables``): None decides as the
        steps go (``bounds_pay``, which sets it); the optimum is the same either way, only its
        cost differs
    """

    lib: Library
    bar_climax: np.ndarray
    bar_durations: np.ndarray
    beta: float = DEFAULT_BETA
    stretch_weight: float = DEFAULT_STRETCH_WEIGHT
    graph: TransitionGraph | None = None
    allowed: np.ndarray | None = None
    repeat_window: int = DEFAULT_REPEAT_WINDOW
    repeat_run: int = DEFAULT_REPEAT_RUN
    bounded: bool | None = None
    _tally: tuple[int, float, float] = (0, 0.0, 0.0)  # exact steps measured, their exact-join and other work
    _runs: OrderedDict = field(default_factory=OrderedDict, repr=False)
    # ((a, b, left, right), bans in it) -> RunTables of the last solve's runs, as solved (no bans)
    # and as the repetition search branched in them: every branch with those bans in the run
    # starts from these, in this solve and the next while the run stays
    _tables: dict = field(default_factory=dict, repr=False)
    _forward: OrderedDict = field(default_factory=OrderedDict, repr=False)  # (a, left) -> rows of RunTables.arrive
    _backward: OrderedDict = field(default_factory=OrderedDict, repr=False)  # (b, right) -> rows of RunTables.leave
    # (side, bar, pin) of a run's end -> the bound rows made from that end's own row (``EndBounds``)
    _bounds: OrderedDict = field(default_factory=OrderedDict, repr=False)
    # (side, bar, pin) of a run's end -> the solve that first had it (a pin kept through solves
    # is likelier to stay than one just set), for the last RUN_CACHE ends
    _ends: OrderedDict = field(default_factory=OrderedDict, repr=False)
    _solves: int = 0

    def __post_init__(self) -> None:
        if self.graph is None:
            self.graph = library_graph(self.lib)
        f = self.lib.features
        self.music = np.abs(self.bar_climax[:, None] - f.climax[None, :])  # [K, M]
        self.factor = stretch_factors(self.bar_durations, f.duration)
        self.stretch = np.abs(np.log2(self.factor))
        self.fits = fits_stretch(self.factor)
        if self.allowed is not None:
            self.fits &= np.asarray(self.allowed, bool)[None, :]
        node = (1 - self.beta) * self.music + self.stretch_weight * self.stretch
        self.node = np.where(self.fits, node, np.inf).astype(np.float32)
        self.relaxer = LayerRelaxer(self.graph, self.beta)
        self._reverse: LayerRelaxer | None = None  # over the reversed graph, for the repetition search
        self._source: np.ndarray | None = None
        self._ids: list[str] | None = None
        self._walked: dict = {}  # steps back along the rows, for one solve (``predecessor``)
        self._pin_edges: dict[tuple[str, int], np.ndarray] = {}
        empty = np.flatnonzero(self.fits.sum(axis=1) < 2)
        if len(empty):
            q = int(empty[0])
            raise LibraryError(
                f"the library is too small for this song: bar {q} ({self.bar_durations[q]:.2f} s) is fitted by "
                f"{int(self.fits[q].sum())} segments within stretch {STRETCH_MIN}-{STRETCH_MAX}"
                f"{' and the tag filter' if self.allowed is not None else ''}; "
                "add dances near this tempo or correct the song's tempo")

    @property
    def n_bars(self) -> int:
        return len(self.bar_climax)

    def pin_edge(self, side: str, m: int) -> np.ndarray:
        """beta C_connect [M] (float32, inf at m) out of pinned segment m ("out") or into it ("in")."""
        key = (side, m)
        if key not in self._pin_edges:
            row = self.graph.row(m) if side == "out" else self.graph.column(m)
            row = (self.beta * row).astype(np.float32)
            row[m] = np.inf
            self._pin_edges[key] = row
            if len(self._pin_edges) > RUN_CACHE:
                self._pin_edges.pop(next(iter(self._pin_edges)))
        return self._pin_edges[key]

    def _solve_run(self, a: int, b: int, left: int | None, right: int | None,
                   banned: dict[int, set[int]] | None = None) -> tuple[list[int], float]:
        """Best segments for free bars a..b-1 between fixed neighbours (None at the song's ends),
        ``banned`` segments excluded from their bars."""
        banned = {q: m for q, m in (banned or {}).items() if a <= q < b and m}
        key = (a, b, left, right, frozenset((q, x) for q, ms in banned.items() for x in ms))
        if key in self._runs:
            self._runs.move_to_end(key)
            return self._runs[key]
        tables = self._new_tables(a, b, left, right, banned)
        if not banned:
            self._tables[((a, b, left, right), frozenset())] = tables
        if self.bounds_pay() and max(len(tables.arrive), len(tables.leave)) < b - a:
            # bounded rows are computed from one end with bounds from the other, and only the
            # bounds are kept: toward the end whose bounds reach further, at first toward the
            # song's end or start when the run reaches one (the end no pin change moves), else
            # toward the pin kept through more solves (the one the user is not changing)
            left_bounds, right_bounds = (sum(a <= q < b for q in kept.lower) for kept in tables.kept_bounds)
            reach = right_bounds - left_bounds
            if reach == 0 and right is None:
                reach = 1
            elif reach == 0 and left is not None:  # a run solved outside ``solve`` counts as new
                since = [self._ends.get(end, self._solves) for end in (("left", a, left), ("right", b, right))]
                reach = since[0] - since[1]
            bar = b - 1 if reach > 0 else a
        else:
            # from whichever end the kept rows reach further (a new pin inside a solved run leaves
            # one half of each new run solved already); at first, from the song's start or end
            # when the run reaches one
            reach = len(tables.leave) - len(tables.arrive)
            bar = a if reach > 0 or (reach == 0 and left is not None) else b - 1
        tables = tables.extended(self, bar, bar)
        through = tables.through(bar)
        m = int(np.argmin(through))
        best = float(through[m])
        if tables.bounded and best > tables.threshold:  # float rounding only: the greedy path is feasible
            tables = tables.with_threshold(np.inf).extended(self, bar, bar)
            if not banned:
                self._tables[((a, b, left, right), frozenset())] = tables
            through = tables.through(bar)
            m = int(np.argmin(through))
            best = float(through[m])
        if not np.isfinite(best):
            raise LibraryError(f"no admissible sequence of segments fills bars {a}-{b - 1} between their pins")
        path = tables.path_through(self, bar, m).tolist()
        self._runs[key] = (path, best)
        while len(self._runs) > RUN_CACHE:
            self._runs.popitem(last=False)
        self._trim_rows()
        return path, best

    def solve(self, pins: dict[int, int] | None = None) -> Fill:
        """The minimum-cost plan with ``pins`` (bar -> segment index) fixed, under the repetition rule.

        The rule is kept by a best-first search over bans: the exact fill runs; its
        first break of the rule (in bar order) branches into one ban per bar that
        could mend it (that segment excluded from that bar). A branch differs from
        its parent by one banned (bar, segment), so its optimum is the parent's best
        path through that bar by any other segment: with the parent's forward and
        backward tables of the run holding the bar, every branch costs one array
        minimum. A branch's own tables are its parent's, recomputed only between
        its ban and the bars its own branches need, and shared by every branch with
        the same bans in that run (kept for the next solve while the run stays). A
        branch dearer than its bounded tables' threshold waits as that lower bound,
        priced under wider ones only once it is the cheapest. The cheapest branch is expanded
        next; the first that keeps the rule is the exact optimum under it. Past the
        budget (REPEAT_SEARCH_WORK of layer-step work), the cheapest open branch
        is mended where it breaks the rule, one bar at a time (``_mend``); the
        benchmark measures the gap to brute force.
        """
        try:
            return self._solve(pins)
        finally:
            self._walked.clear()  # it holds the rows it read

    def _solve(self, pins: dict[int, int] | None) -> Fill:
        pins = dict(pins or {})
        K = self.n_bars
        for q, m in pins.items():
            if not 0 <= q < K:
                raise LibraryError(f"pin on bar {q}: the song has bars 0-{K - 1}")
        pinned = set(pins)
        rule = (self._source_order(), self.repeat_window, self.repeat_run)
        runs = self._free_runs(pins)
        run_of = {q: r for r in runs for q in range(r[0], r[1])}

        def bannable(banned, q, m):
            return m not in banned.get(q, ()) and len(banned.get(q, ())) < int(self.fits[q].sum()) - 1

        def with_ban(banned, q, m):
            trial = {k: set(v) for k, v in banned.items()}
            trial.setdefault(q, set()).add(m)
            return trial

        def key_of(banned):
            return frozenset((q, m) for q, ms in banned.items() for m in ms)

        def bans_in(banned, run):
            return frozenset((q, m) for q, ms in banned.items() if run[0] <= q < run[1] for m in ms)

        try:
            segments = self._solve_pinned(pins)
        except LibraryError:
            raise LibraryError("no admissible sequence of segments fills the song between its pins") from None
        # entries: (cost, order, bans, segments or the recipe for them, tables by run of the parent,
        # bans not yet in those tables, the parent's cost while the cost is only a lower bound);
        # a branch's path is recovered only when it is taken
        root = (self.cost_terms(segments, pinned)[3], 0, {}, segments, {}, (), None)
        seen = {key_of({})}
        relaxers = (self.relaxer, self.reverse_relaxer())
        start = sum(r.work for r in relaxers)

        def segments_of(entry) -> np.ndarray:
            if isinstance(entry[3], np.ndarray):
                return entry[3]
            parent, run, q, m, _ = entry[3]
            trial = parent.copy()
            trial[run[0]:run[1]] = entry[4][run].best_avoiding(self, q, m)
            return trial

        def priced(entry, rival: float) -> tuple:
            """The entry priced again under wider thresholds: exact, or a lower bound of at least
            ``rival`` (the next entry's cost), where the search takes that one first. The widened
            tables serve every branch with the same bans in this run."""
            cost, order, banned, recipe, tables, pending, parent_cost = entry
            _, run, q, m, span = recipe
            key = (run, bans_in(banned, run) - {(q, m)})
            widened = self._tables.get(key, tables[run]).extended(self, *span)
            best_run = float(widened.through(q).min())
            tables[run] = self._tables[key] = widened.exact_avoiding(self, q, m, *span, rival - parent_cost + best_run)
            best_run, branch = tables[run].through_avoiding(q, m)
            if tables[run].bounded and branch > tables[run].threshold:
                return (parent_cost + tables[run].threshold - best_run, order, banned, recipe, tables, pending,
                        parent_cost)
            return (parent_cost + branch - best_run, order, banned, recipe, tables, pending, None)

        def expand(entry, segments, found, allowance: float) -> list[tuple] | None:
            """The branches of ``entry`` that mend its first break ``found``, each at its exact cost or,
            where dearer than its tables' threshold, at a lower bound; None when the layer steps
            that takes would pass ``allowance`` of work."""
            cost, _, banned, _, inherited, pending, _ = entry
            tables, spans = dict(inherited), {}
            for run in {run_of[q] for q, _ in found}:
                inside = [q for q, _ in found if run[0] <= q < run[1]]
                key = (run, bans_in(banned, run))
                if key not in self._tables:  # from the parent's, else the run's as solved
                    own = [(q, m) for q, m in pending if run[0] <= q < run[1]] if run in tables else list(key[1])
                    self._tables[key] = (tables.get(run) or self._run_tables(run)).with_bans(own)
                tables[run] = self._tables[key]
                spans[run] = (min(inside), max(inside))
            steps = sum(tables[run].steps_to(*span) for run, span in spans.items())
            if steps * (self.relaxer.n_edges + WORK_PER_STEP) > allowance:
                return None
            for run, span in spans.items():
                tables[run].extended(self, *span)
            children = []
            for q, m in found:
                child = with_ban(banned, q, m)
                if not bannable(banned, q, m) or key_of(child) in seen:
                    continue
                seen.add(key_of(child))
                run = run_of[q]
                best_run, branch = tables[run].through_avoiding(q, m)
                recipe = (segments, run, q, m, spans[run])
                if tables[run].bounded and branch > tables[run].threshold:
                    # dearer than the threshold, by how much is not known yet: a lower bound on the
                    # branch, priced only if it is ever the cheapest (``priced``)
                    children.append((cost + tables[run].threshold - best_run, len(seen), child, recipe, tables,
                                     ((q, m),), cost))
                elif np.isfinite(branch):  # else no admissible sequence with these bans
                    children.append((cost + branch - best_run, len(seen), child, recipe, tables, ((q, m),), None))
            return children

        def make_top_exact(heap) -> None:
            while heap and heap[0][6] is not None:
                entry = priced(heap[0], min((e[0] for e in heap[1:3]), default=np.inf))
                if np.isfinite(entry[0]):
                    heapq.heapreplace(heap, entry)
                else:  # no admissible sequence with these bans
                    heapq.heappop(heap)

        heap, plan = [root], None
        while heap:
            make_top_exact(heap)
            if not heap:
                break
            entry = heap[0]
            segments = segments_of(entry)
            found = repetition_violation(segments, pinned, *rule, every_choice=True)
            if found is None:
                plan = self.plan_of(segments, pinned)
                break
            children = expand(entry, segments, found, REPEAT_SEARCH_WORK - (sum(r.work for r in relaxers) - start))
            if children is None:
                break
            heapq.heappop(heap)
            for child in children:
                heapq.heappush(heap, child)
        if plan is None:  # out of budget: the cheapest open branch, each next break mended where it is
            make_top_exact(heap)
            segments = segments_of(heap[0] if heap else root).copy()
            mended, left = 0, set()
            for mended in range(K * max(self.repeat_window, self.repeat_run, 1)):
                found = repetition_violation(segments, pinned, *rule, every_choice=True)
                if found is None or not self._mend(segments, found, rule[0], left):
                    break
            plan = replace(self.plan_of(segments, pinned), mended=mended)
        self._keep_tables(runs)
        return plan

    def _mend(self, segments: np.ndarray, found: list[tuple[int, int]], source: np.ndarray,
              left: set[tuple[int, int]]) -> bool:
        """Mend one break of the repetition rule in place: of the (bar, segment) choices ``found``,
        the bar whose cheapest other segment (node cost and exact joins to its two neighbours as
        they are) breaks no rule there costs least takes that segment. ``left`` collects the
        (bar, segment) pairs mended away, which never return, so mending ends. False when no bar
        has such a segment."""
        best = (np.inf, -1, -1)
        for q, m in found:
            banned = list(segments[max(0, q - self.repeat_window + 1):q + self.repeat_window])  # m among them
            banned += [b for p, b in left if p == q]
            for b, cost in self._cheapest_between(segments, q, banned):
                if cost >= best[0]:
                    break
                trial = segments.copy()
                trial[q] = b
                if not repeats_a_run_at(trial, q, source, self.repeat_run):
                    best = (cost, q, b)
                    break
        if not np.isfinite(best[0]):
            return False
        left.add((best[1], int(segments[best[1]])))
        segments[best[1]] = best[2]
        return True

    def _cheapest_between(self, segments: np.ndarray, q: int, banned: list[int]):
        """Yield (segment, cost) for bar ``q`` between its neighbours in ``segments``, cheapest
        first, at most MEND_CANDIDATES: node cost plus the exact joins from the segment before and
        into the one after. Exact joins are computed in order of a lower bound (a neighbour's
        listed joins, its deep floor for the others) and only until the bound passes the next
        cheapest, not for every segment."""
        g, M = self.graph, self.node.shape[1]
        ends = [(int(segments[q - 1]), g.succ, g.succ_cost, "out")] if q > 0 else []
        ends += [(int(segments[q + 1]), g.pred, g.pred_cost, "in")] if q < self.n_bars - 1 else []
        bound = self.node[q].astype(float)
        for seg, listed, listed_cost, side in ends:
            low = np.full(M, 0.0 if g.complete else float(listed_cost[seg, -1]))
            low[listed[seg]] = listed_cost[seg]
            low *= 1 - 1e-6  # the lists' float32 costs and exact joins round differently
            low[seg] = np.inf  # a segment never follows itself
            bound += self.beta * low
        bound[banned] = np.inf
        order = ascending_start(bound, MEND_SORTED)  # sorting all took a quarter of a mend at 19,000 segments
        known: list[tuple[float, int]] = []  # a heap of exact costs not yet yielded
        done = given = 0
        while given < MEND_CANDIDATES:
            if len(order) < M and done + MEND_CANDIDATES > len(order):  # the start is the whole order's
                order = np.argsort(bound, kind="stable")
            frontier = bound[order[done]] if done < M else np.inf
            if known and known[0][0] <= frontier:
                cost, b = heapq.heappop(known)
                given += 1
                yield b, cost
                continue
            if not np.isfinite(frontier):
                return
            batch = order[done:done + MEND_CANDIDATES]
            batch = batch[np.isfinite(bound[batch])]
            done += MEND_CANDIDATES
            cost = self.node[q, batch].astype(float)
            if ends:  # both neighbours' joins in one call (a call's own work was most of a small one)
                a, b = zip(*[(np.full(len(batch), seg), batch) if side == "out" else (batch, np.full(len(batch), seg))
                             for seg, *_, side in ends])
                pairs = g.pair_costs(np.concatenate(a), np.concatenate(b)).reshape(len(ends), len(batch))
                for (seg, *_), pair in zip(ends, pairs):
                    cost += self.beta * np.where(batch == seg, np.inf, pair)
            for c, b in zip(cost.tolist(), batch.tolist()):
                heapq.heappush(known, (c, b))

    def _free_runs(self, pins: dict[int, int]) -> list[tuple[int, int, int | None, int | None]]:
        """(first bar, end bar, pinned segment before, after) of each run of free bars."""
        K = self.n_bars
        bounds = [-1] + sorted(pins) + [K]
        return [(lo + 1, hi, pins.get(lo), pins.get(hi)) for lo, hi in zip(bounds[:-1], bounds[1:]) if hi - lo > 1]

    def _new_tables(self, a: int, b: int, left: int | None, right: int | None,
                    banned: dict[int, set[int]]) -> "RunTables":
        """The dynamic-programme tables of free bars a..b-1 under ``banned``, with the rows and
        bound rows kept from earlier solves (fill them further with ``RunTables.extended``). Rows
        from the run's first bar depend only on (a, left), rows from its last only on (b, right)."""
        def kept(store: OrderedDict, key: tuple, new):
            if key not in store:
                store[key] = new()
            store.move_to_end(key)
            return store[key]

        def pin_row(side: str, pin: int | None) -> list[np.ndarray]:
            return [self.pin_edge(side, pin) if pin is not None else np.zeros(self.node.shape[1], np.float32)]
        tables = RunTables(a, [self.node[q] for q in range(a, b)], kept(self._forward, (a, left), lambda: pin_row("out", left)),
                           kept(self._backward, (b, right), lambda: pin_row("in", right)),
                           kept_bounds=(kept(self._bounds, ("left", a, left), EndBounds),
                                        kept(self._bounds, ("right", b, right), EndBounds)))
        return tables.with_bans([(q, m) for q, ms in banned.items() if a <= q < b for m in ms])

    def prepare(self, pins: dict[int, int], should_stop=lambda: False) -> bool:
        """Idle time after a solve with ``pins``, for a bounded filler: make the lower-bound rows from
        both ends of every run, then, within PREPARE_WORK, the exact rows from both ends, then the
        ends' lower-bound rows on past the pins beyond. Moving any one pin (or pinning a bar inside
        a run) next finds each new run's rows from its other end kept: exact, its optimum is one
        array minimum away; bounds only, its first move at least makes no chain of them (about
        30 ms on a real-capture library of 2,250 segments); removing one finds the merged run's
        bounds from both its ends.
        A filler that has not solved yet (its plan restored from a file) solves ``pins`` first, as
        the next generate would: that decides whether it bounds, and keeps the runs solved.
        Stops between rows once ``should_stop()``; whether all were made."""
        if not self._solves:
            if should_stop():
                return False
            self.solve(pins)
        if not self.bounds_pay():
            return True
        runs = [self._new_tables(*run, {}) for run in self._free_runs(pins) if run[1] - run[0] > 1]
        done = all(tables.keep_bounds_from_ends(self, should_stop) for tables in runs)
        relaxers = (self.relaxer, self.reverse_relaxer())
        start = sum(r.work for r in relaxers)
        spent = lambda: sum(r.work for r in relaxers) - start > PREPARE_WORK
        done = all([tables.keep_exact_rows(self, lambda: should_stop() or spent()) for tables in runs]) and done
        done = self._keep_bounds_past_pins(pins, should_stop) and done
        self._trim_rows()
        return done

    def _keep_bounds_past_pins(self, pins: dict[int, int], should_stop) -> bool:
        """Chain the lower-bound rows of each run end whose exact rows reach through the run on past
        the pins beyond, to the song's first or last bar (``prepare``, once the exact rows are
        made): they hold for any run with that end and are what a bounded run would chain from
        those rows, so a removed pin finds the merged run's bounds made, not a chain of one row per
        bar of the run it joins (about 15 ms on a real-capture library of 2,250 segments). Whether all
        were made before ``should_stop()``."""
        for a, b, left, right in self._free_runs(pins):
            for end, exact, step in ((("left", a, left), self._forward.get((a, left)), self.relaxer),
                                     (("right", b, right), self._backward.get((b, right)), self.reverse_relaxer())):
                kept = self._bounds.get(end)
                if kept is None or not exact or len(exact) < b - a:
                    continue
                if end[0] == "left":
                    start = a + len(exact) - 1
                    bars, before = range(start + 1, self.n_bars), -1
                else:
                    start = b - len(exact)
                    bars, before = range(start - 1, -1, -1), 1
                row = exact[-1]
                for q in bars:
                    if kept.start.get(q) != start or q not in kept.lower:
                        if should_stop():
                            return False
                        kept.lower[q], kept.start[q] = step.lower(row + self.node[q + before]), start
                    row = kept.lower[q]
        return True

    def _trim_rows(self) -> None:
        """Drop the least recently used kept rows and bound rows beyond KEPT_ROWS_BYTES."""
        budget = KEPT_ROWS_BYTES // (4 * self.node.shape[1])
        stores = (self._forward, self._backward, self._bounds)
        rows = lambda st: sum(len(kept.lower) + len(kept.listed) if st is self._bounds else len(kept)
                              for kept in st.values())
        while sum(map(rows, stores)) > budget and any(stores):
            max(stores, key=rows).popitem(last=False)

    def bounds_pay(self) -> bool:
        """Whether exact tables should become bounded from the next step on: as ``bounded`` says,
        else once BOUND_AFTER_STEPS measured steps (``measuring``) spent more on exact joins than on the rest
        (bounding costs about two more readings of the first lists per step and saves most of
        the exact joins, but rows it computes cannot be kept for later solves, only the bound
        rows made from a run's end)."""
        if self.bounded is None:
            steps, exact, other = self._tally
            if steps >= BOUND_AFTER_STEPS and exact > other:
                self.bounded = True  # once: bounded steps do few exact joins, so the tally would swing back
        return bool(self.bounded)

    @contextmanager
    def measuring(self, step: LayerRelaxer, counted: bool):
        """Count the work of the exact layer step inside into the tally ``bounds_pay`` reads, when
        ``counted``: not the first step from a run's end, whose costs (the node costs alone
        when no pin is there) are all about equal, the worst case of every library."""
        work, exact = step.work, step.exact_work
        yield
        if counted:
            done = step.exact_work - exact
            self._tally = (self._tally[0] + 1, self._tally[1] + done, self._tally[2] + step.work - work - done)

    def predecessor(self, step: LayerRelaxer, row: np.ndarray, node: np.ndarray, b: int, best: float) -> int:
        """``step.predecessor``, remembered by the row and node arrays it reads until the solve ends:
        tables that share a run's rows (a repetition search's branches with the same bans on one
        side of a bar) walk the same paths back, most of a search's walks (841 steps back, 128
        different, in one real-capture re-fill). A row's exact entry is the least over the
        same joins in every tables it is in, so its predecessor is too."""
        key = (id(step), id(row), id(node), b)
        known = self._walked.get(key)
        if known is not None and known[0] is row and known[1] is node:  # ids are reused once arrays go
            return known[2]
        a = step.predecessor(row, node, b, best)
        self._walked[key] = (row, node, a)
        return a

    def reverse_relaxer(self) -> LayerRelaxer:
        """The layer step over the reversed graph (the backward passes of the repetition search)."""
        if self._reverse is None:
            self._reverse = LayerRelaxer(self.graph.reversed(), self.beta)
        return self._reverse

    def _source_order(self) -> np.ndarray:
        """[M, 2] (dance, bar) of each segment: consecutive bars of one dance follow each other."""
        if self._source is None:  # once: about a millisecond at 2,000 segments, every solve reads it
            self._source = np.array([[s.dance, s.bar] for s in self.lib.segments])
        return self._source

    def _solve_pinned(self, pins: dict[int, int]) -> np.ndarray:
        """The exact fill with ``pins`` and no repetition rule, one cached run at a time."""
        segments = np.empty(self.n_bars, dtype=int)
        for q, m in pins.items():
            segments[q] = m
        runs = self._free_runs(pins)
        self._tables = {key: t for key, t in self._tables.items() if key[0] in runs}  # this solve's only
        self._solves += 1
        for a, b, left, right in runs:
            for end in (("left", a, left), ("right", b, right)):
                self._ends.setdefault(end, self._solves)
                self._ends.move_to_end(end)
        while len(self._ends) > RUN_CACHE:
            self._ends.popitem(last=False)
        for a, b, left, right in runs:
            segments[a:b] = self._solve_run(a, b, left, right)[0]
        return segments

    def _keep_tables(self, runs: list[tuple]) -> None:
        """Keep for later solves the tables of ``runs`` only: each run's as solved, and of those the
        repetition search made under bans (it may make hundreds) the most recent, up to
        KEPT_ROWS_BYTES of rows."""
        budget = KEPT_ROWS_BYTES // (4 * self.node.shape[1])
        kept = {}
        for key, tables in reversed(self._tables.items()):
            if key[0] not in runs:
                continue
            if key[1]:
                budget -= len(tables.arrive) + len(tables.leave)
                if budget < 0:
                    continue
            kept[key] = tables
        self._tables = dict(reversed(kept.items()))

    def _run_tables(self, run: tuple[int, int, int | None, int | None]) -> "RunTables":
        """The tables a run of the last solve was solved with (their rows, bounded or not, hold for
        every branch that bans nothing in it), else new ones."""
        return self._tables.get((run, frozenset())) or self._new_tables(*run, {})

    def cost_terms(self, segments: np.ndarray, pinned: set[int] = frozenset()) -> tuple[np.ndarray, ...]:
        """connect, music, stretch [K] of a given segment per bar, and the total (inf where a free bar
        breaks the stretch range or a segment fills two consecutive bars not both pinned)."""
        K = self.n_bars
        bars = np.arange(K)
        connect = np.zeros(K)
        connect[1:] = self.graph.pair_costs(segments[:-1], segments[1:])
        music = self.music[bars, segments]
        stretch = self.stretch[bars, segments]
        total = float(self.beta * connect.sum() + (1 - self.beta) * music.sum() + self.stretch_weight * stretch.sum())
        free = np.ones(K, bool)
        free[list(pinned)] = False
        repeated = (segments[1:] == segments[:-1]) & (free[1:] | free[:-1])
        if repeated.any() or (free & ~self.fits[bars, segments]).any():
            total = float("inf")
        return connect, music, stretch, total

    def plan_of(self, segments: np.ndarray, pinned: set[int] = frozenset()) -> Fill:
        """The Fill and its costs for a given segment per bar (pinned bars may exceed the stretch range)."""
        connect, music, stretch, total = self.cost_terms(segments, pinned)
        bars = np.arange(self.n_bars)
        if self._ids is None:  # once: every solve ends here, and listing them took most of its 0.4 ms
            self._ids = [s.id for s in self.lib.segments]
        ids = self._ids
        return Fill([BarChoice(int(q), int(segments[q]), ids[segments[q]], int(q) in pinned, float(connect[q]),
                               float(music[q]), float(stretch[q]), float(self.factor[q, segments[q]]))
                     for q in bars], total)


@dataclass
class EndBounds:
    """The bound rows made from one end of a run, by bar, kept by the filler for later runs with
    that end: ``lower`` rows (lower bounds on the rest of the run toward that end, under any
    threshold and ban), chained from the end's own row or, where ``start`` says, from a later
    exact row of that end (a tighter chain: ``Filler.prepare`` makes those on past the pins), and
    ``listed`` rows (the least paths over the first lists from the end's own row, whose cost is a
    bounded run's threshold; for unbanned nodes)."""

    lower: dict[int, np.ndarray] = field(default_factory=dict)
    listed: dict[int, np.ndarray] = field(default_factory=dict)
    start: dict[int, int] = field(default_factory=dict)  # bar -> the bar of the exact row its chain starts from


@dataclass
class RunTables:
    """The dynamic programme of one run of free bars, forward and backward, filled as needed.

    nodes : n rows [M], node cost of each segment at each bar of the run
    arrive : rows [M] from the run's first bar on, arrive[i] the least cost of reaching segment
        B at bar i, before its node cost (valid for i < len(arrive))
    leave : rows [M] from the run's last bar back, leave[j] the least cost of the rest of the
        run after bar n - 1 - j from segment B
    threshold : None while every row is exact. Where exact rows cost much (libraries whose joins
        are all about as good, so the layer step's bounds prove little), the tables become
        bounded: a feasible path's cost plus a margin is the threshold, and a later row is
        computed only for the segments whose path through them can cost no more
        (``LayerRelaxer.relax`` with ``within``), from lower bounds on the rest of the run
        (``LayerRelaxer.lower`` rows, ``ahead`` and ``behind``). A bounded ``through`` is exact
        wherever it is at most the threshold and above it elsewhere. inf: exact, never bounded.
    Rows are appended, never changed, so the lists can be the filler's kept rows (exact rows
    only: bounded tables take copies). Paths are recovered one bar at a time by the layer steps
    (``LayerRelaxer.predecessor``).
    """

    first: int
    nodes: list[np.ndarray]
    arrive: list[np.ndarray]
    leave: list[np.ndarray]
    threshold: float | None = None
    ahead: dict[int, np.ndarray] = field(default_factory=dict, repr=False)  # lower bounds on leave_at(i)
    behind: dict[int, np.ndarray] = field(default_factory=dict, repr=False)  # lower bounds on arrive[i]
    # those of them made from exact rows: bounds under any threshold (the others may come from
    # bounded rows, above the truth where a path passes this threshold, so not under a wider one)
    exact_bounds: tuple[dict, dict] = field(default_factory=lambda: ({}, {}), repr=False)
    # the filler's store of the bound rows made from the run's first and last bar's own row
    # (``EndBounds``: they depend only on that end and the unbanned nodes, so a later run with that
    # end reuses them); with ``banned`` nodes only the lower rows hold (a ban only makes paths
    # dearer) and nothing is added
    kept_bounds: tuple["EndBounds | None", "EndBounds | None"] = (None, None)
    banned: bool = False
    # of bounded tables, how many rows of arrive and of leave were computed before the bounding:
    # exact, so tables under another threshold keep them (kept rows of a run's ends, e.g. those
    # the idle preparation makes, save the widened tables their steps)
    exact_rows: tuple[int, int] = (1, 1)

    def __post_init__(self) -> None:
        # the lower rows kept from the run's ends are lower bounds under any threshold and ban:
        # widened or banned tables start with them rather than stepping them again
        n = len(self.nodes)
        for kept, rows in zip(self.kept_bounds, self.exact_bounds[::-1]):
            for q, low in (kept.lower if kept is not None else {}).items():
                if 0 <= q - self.first < n:
                    rows.setdefault(q - self.first, low)
        for rows, exact in zip((self.ahead, self.behind), self.exact_bounds):
            for p, low in exact.items():
                rows.setdefault(p, low)

    @property
    def forward_to(self) -> int:
        return min(len(self.arrive), len(self.nodes)) - 1

    @property
    def backward_from(self) -> int:
        return len(self.nodes) - min(len(self.leave), len(self.nodes))

    @property
    def bounded(self) -> bool:
        return self.threshold is not None and np.isfinite(self.threshold)

    def forward(self, i: int) -> np.ndarray:
        """[M] least cost of the run's bars up to and including bar i, ending in each segment."""
        return self.arrive[i] + self.nodes[i]

    def leave_at(self, i: int) -> np.ndarray:
        """[M] least cost of the run's bars after bar i, from each segment at bar i."""
        return self.leave[len(self.nodes) - 1 - i]

    def with_bans(self, bans: list[tuple[int, int]]) -> "RunTables":
        """Tables with (bar, segment) ``bans`` added: a ban at bar i changes arrive only after i and
        leave only before it, so the rows kept are those up to the first ban and from the last.
        A ban only makes paths dearer, so bounded tables keep their threshold and lower bounds."""
        if not bans:
            return self
        nodes = list(self.nodes)
        for q, m in bans:
            i = q - self.first
            nodes[i] = nodes[i].copy()
            nodes[i][m] = np.inf
        bars = [q - self.first for q, _ in bans]
        arrive, leave = self.arrive[:min(bars) + 1], self.leave[:len(nodes) - max(bars)]
        exact = (min(self.exact_rows[0], len(arrive)), min(self.exact_rows[1], len(leave)))
        return RunTables(self.first, nodes, arrive, leave, self.threshold, dict(self.ahead), dict(self.behind),
                         self.exact_bounds, self.kept_bounds, banned=True, exact_rows=exact)

    def with_threshold(self, threshold: float) -> "RunTables":
        """The same run bounded by another threshold (inf: exact), from its exact rows again."""
        ahead, behind = self.exact_bounds
        arrive, leave = self.exact_rows
        return RunTables(self.first, self.nodes, self.arrive[:arrive], self.leave[:leave], threshold, dict(ahead),
                         dict(behind), self.exact_bounds, self.kept_bounds, self.banned, self.exact_rows)

    def steps_to(self, lo: int, hi: int) -> int:
        """The layer steps ``extended(filler, lo, hi)`` takes."""
        return max(0, hi - self.first - self.forward_to) + max(0, self.backward_from - (lo - self.first))

    def extended(self, filler: "Filler", lo: int, hi: int) -> "RunTables":
        """The tables filled for paths through bars lo..hi (forward through hi, backward through lo);
        exact tables become bounded on the way when bounding pays (``_step``)."""
        a, n = self.first, len(self.nodes)
        for i in range(self.forward_to + 1, hi - a + 1):
            row = self._step(filler, i, +1, from_end=i == 1)  # first: bounding replaces the lists
            self.arrive.append(row)
        for i in range(self.backward_from - 1, lo - a - 1, -1):
            row = self._step(filler, i, -1, from_end=i == n - 2)
            self.leave.append(row)
        return self

    def _step(self, filler: "Filler", i: int, direction: int, from_end: bool) -> np.ndarray:
        """The row of bar i, arrive[i] (``direction`` +1) or leave_at(i) (-1), from its neighbour's.

        Exact while the tables are; an exact step is measured for ``Filler.bounds_pay`` and,
        while the filler has not decided, deferred when its exact joins would cost more than
        the rest of it: the tables are then bounded from here and the step is taken bounded.
        A step ``from_end`` (the first from the run's end: with no pin there, its costs are the
        node costs alone, about equal in every library) is not measured, and its deferral says
        nothing: the step after it decides instead, probed on the row this one reached
        (``_next_step_defers``), so that a library that needs bounding skips this step's exact
        joins too (the costliest of all: about a second at 20,000 segments).
        """
        forward, backward = filler.relaxer, filler.reverse_relaxer()
        step = forward if direction > 0 else backward
        cost = self.forward(i - 1) if direction > 0 else self.nodes[i + 1] + self.leave_at(i + 1)
        # only an exact step reads it: a bounded one's limits are -inf wherever the node is inf
        needed = None if self.bounded else np.isfinite(self.nodes[i])
        if self.threshold is None and filler.bounds_pay():
            self._bound(filler, i - direction, direction)
        if self.threshold is None:
            try:
                with filler.measuring(step, not from_end):
                    return step.relax(cost, needed, defer=filler.bounded is None)
            except ExactJoinsDeferred as deferred:
                if from_end and not self._next_step_defers(filler, step, deferred.row + self.nodes[i], i + direction):
                    return step.relax(cost, needed)
                filler.bounded = True
                self._bound(filler, i - direction, direction)
        if not self.bounded:  # no feasible path to bound with: exact for good
            return step.relax(cost, needed)
        rest = self._lower_leave(filler, i) if direction > 0 else self._lower_arrive(filler, i)
        return step.relax(cost, within=self.threshold - self.nodes[i] - rest)

    def _next_step_defers(self, filler: "Filler", step: LayerRelaxer, cost: np.ndarray, after: int) -> bool:
        """Whether the step into bar ``after``, measured, defers its exact joins from ``cost``, the row
        of the deferred step before it (an upper bound, exact wherever the lists prove it) plus its
        node costs: a probe that costs about what that step would. False where the run has no
        bar ``after``."""
        if not 0 <= after < len(self.nodes):
            return False
        try:
            with filler.measuring(step, True):
                step.relax(cost, np.isfinite(self.nodes[after]), defer=True)
        except ExactJoinsDeferred:
            return True
        return False

    def _lower_leave(self, filler: "Filler", i: int) -> np.ndarray:
        """A lower bound on leave_at(i): the row itself where computed (a bounded row is above the
        true one only where the path through it passes the threshold), else a lower-bound row.
        Bounded tables whose lower bounds on arrive reach bar i take their backward rows on to
        it instead (a bounded step reads a few segments' joins, a ``lower`` row every segment's
        own deep list); otherwise ``lower`` steps back from the last computed row (the rows
        kept from the run's end, where the chain starts there)."""
        if i >= self.backward_from:
            return self.leave_at(i)
        if i in self.ahead:
            return self.ahead[i]
        if self.bounded and all(p in self.behind for p in range(i, self.backward_from) if p > self.forward_to):
            self.extended(filler, self.first + i, self.first + self.forward_to)
            return self.leave_at(i)
        j = next((p for p in range(i, self.backward_from) if p in self.ahead), self.backward_from)
        return self._lower_chain(j, range(j - 1, i - 1, -1), 1, self._lower_step(filler, 1))

    def _lower_arrive(self, filler: "Filler", i: int) -> np.ndarray:
        """A lower bound on arrive[i], as ``_lower_leave`` from the other end."""
        if i <= self.forward_to:
            return self.arrive[i]
        if i in self.behind:
            return self.behind[i]
        if self.bounded and all(p in self.ahead for p in range(self.forward_to + 1, i + 1) if p < self.backward_from):
            self.extended(filler, self.first + self.backward_from, self.first + i)
            return self.arrive[i]
        j = next((p for p in range(i, self.forward_to, -1) if p in self.behind), self.forward_to)
        return self._lower_chain(j, range(j + 1, i + 1), 0, self._lower_step(filler, 0))

    def _lower_step(self, filler: "Filler", end: int):
        """The step of a chain of lower rows (``_lower_chain``) from bar p's neighbour's row to bar p's,
        into ``behind`` (``end`` 0: from bar p - 1) or ``ahead`` (1: from bar p + 1)."""
        if end == 0:
            return lambda row, p: filler.relaxer.lower(row + self.nodes[p - 1])
        return lambda row, p: filler.reverse_relaxer().lower(self.nodes[p + 1] + row)

    def keep_bounds_from_ends(self, filler: "Filler", should_stop) -> bool:
        """Make the lower rows from the run's first and from its last bar's own row through the
        whole run, kept by the filler for later runs with either end (``_lower_chain``), one row
        at a time while ``should_stop()`` says no; whether all were made."""
        n = len(self.nodes)
        for end, bars in ((0, range(1, n)), (1, range(n - 2, -1, -1))):
            for made in range(1, len(bars) + 1):
                if should_stop():
                    return False
                self._lower_chain(0 if end == 0 else n - 1, bars[:made], end, self._lower_step(filler, end))
        return True

    def keep_exact_rows(self, filler: "Filler", should_stop) -> bool:
        """Fill the exact rows from the run's first bar through its last and back (unbounded tables:
        their rows are the filler's kept rows of the run's ends), one row at a time while
        ``should_stop()`` says no; an end whose row's exact joins would pass PREPARE_ROW_JOIN_WORK
        makes no more (a run's end with no pin, whose costs are all about equal, may cost far more
        than one with). Whether all were made."""
        n, done = len(self.nodes), True
        steps = ((self.arrive, filler.relaxer, lambda: self.forward_to + 1, lambda i: self.forward(i - 1)),
                 (self.leave, filler.reverse_relaxer(), lambda: self.backward_from - 1,
                  lambda i: self.nodes[i + 1] + self.leave_at(i + 1)))
        for rows, step, bar, cost in steps:
            try:
                while 0 <= bar() < n:
                    if should_stop():
                        return False
                    i = bar()
                    rows.append(step.relax(cost(i), np.isfinite(self.nodes[i]), defer_over=PREPARE_ROW_JOIN_WORK))
            except ExactJoinsDeferred:
                done = False
        return done

    def _lower_chain(self, j: int, bars: range, end: int, step) -> np.ndarray:
        """Lower rows stepped from bar j's row (``step(row, p)`` gives bar p's) through ``bars`` into
        ``behind`` (``end`` 0) or ``ahead`` (1); the last one. A chain from the run's first or last
        bar's own row makes exact bounds, under any threshold: those are read from the filler's
        kept rows of that end and added to them, while no node is banned."""
        rows = self.ahead if end else self.behind
        kept = self.kept_bounds[end]
        from_end = j == (len(self.nodes) - 1 if end else 0) and kept is not None and not self.banned
        row = rows[j] if j in rows else self.leave_at(j) if end else self.arrive[j]
        for p in bars:
            q = self.first + p
            if not from_end:
                row = step(row, p)
            elif q in kept.lower:
                row = kept.lower[q]
            else:
                row = kept.lower[q] = step(row, p)
            rows[p] = row
            if from_end:
                self.exact_bounds[1 - end][p] = row
        return row

    def _bound(self, filler: "Filler", i: int, direction: int) -> None:
        """Bound the tables from bar i on (its row exact) in ``direction`` (+1 forward, -1 backward),
        up to the bar ``known`` where exact rows from the run's other end begin.

        The threshold is the cheaper of two feasible paths' costs, plus BOUND_MARGIN of it: the
        least path that takes only the joins the first lists hold (its rows computed in the same
        pass as the lower bounds), and the path the lower bounds rank cheapest, bar by bar,
        costed with its exact joins (better where the short lists miss the joins that suit
        the music).
        """
        self.exact_rows = (len(self.arrive), len(self.leave))
        self.arrive, self.leave = list(self.arrive), list(self.leave)  # the kept rows stay exact
        if direction > 0:
            step, rows, known = filler.reverse_relaxer(), self.ahead, self.backward_from
            bars = range(known - 1, i - 1, -1)  # rows of leave_at(p), each from bar p + 1
            exact, nodes = self.leave_at(known), [self.nodes[p + 1] for p in bars]
            here = self.forward(i)
            own_row = known == len(self.nodes) - 1
            kept = self.kept_bounds[1]
        else:
            step, rows, known = filler.relaxer, self.behind, self.forward_to
            bars = range(known + 1, i + 1)  # rows of arrive[p], each from bar p - 1
            exact, nodes = self.arrive[known], [self.nodes[p - 1] for p in bars]
            here = self.nodes[i] + self.leave_at(i)
            own_row = known == 0
            kept = self.kept_bounds[0]
        # the end's kept bounds, where they are chained from the row at ``known`` (its own row, or
        # from the end's exact rows on: ``Filler.prepare``); the listed rows are cheap, made from
        # that row all the same
        start = self.first + known
        if kept is not None and not own_row and any(kept.start.get(self.first + p) != start for p in bars):
            kept = None
        if not bars:  # the exact rows from the other end reach bar i: its optimum is known
            cost = float(np.min(here + (self.leave_at(i) if direction > 0 else self.arrive[i])))
        else:
            # the unbanned listed paths may pass a ban: banned tables read no kept listed rows
            lower, listed = ({}, {}) if kept is None else (kept.lower, {} if self.banned or not own_row else kept.listed)
            bar_of = [self.first + p for p in bars]
            lows, highs = step.bound_chains(exact, nodes, [lower.get(q) for q in bar_of], [listed.get(q) for q in bar_of])
            for p, q, low, high in zip(bars, bar_of, lows, highs):
                if kept is not None and own_row and not self.banned:
                    lower[q], listed[q] = low, high
                rows[p] = low
            high = highs[-1]
            self.exact_bounds = (dict(self.ahead), dict(self.behind))
            walk = list(bars)[::-1][1:] + [known]  # the bars after i, in walking order
            # the walk runs toward ``known``, against the rows: over the other step's graph
            walker = filler.relaxer if direction > 0 else filler.reverse_relaxer()
            ranked = ranked_path_cost(here, rows[i], [self.nodes[p] for p in walk],
                                      [rows[p] for p in walk[:-1]] + [exact], walker)[0]
            cost = min(float(np.min(here + high)), ranked)
        margin = KNOWN_BOUND_MARGIN if not bars else BOUND_MARGIN
        self.threshold = cost + margin * abs(cost) if np.isfinite(cost) else np.inf

    def through(self, bar: int) -> np.ndarray:
        """[M] least cost of the whole run with each segment at ``bar`` (extended through it)."""
        i = bar - self.first
        return self.forward(i) + self.leave_at(i)

    def through_avoiding(self, bar: int, segment: int) -> tuple[float, float]:
        """The run's least cost, and its least without ``segment`` at ``bar``."""
        through = self.through(bar)
        best = float(through.min())
        through[segment] = np.inf
        return best, float(through.min())

    def exact_avoiding(self, filler: "Filler", bar: int, segment: int, lo: int, hi: int,
                       enough: float = np.inf) -> "RunTables":
        """Tables whose ``through_avoiding(bar, segment)`` is exact, extended through lo..hi: these,
        or the run again under wider thresholds (bounded tables know a path dearer than their
        threshold only as dearer), exact at last, or widened at least once and as far as ``enough``."""
        tables = self
        best, branch = tables.through_avoiding(bar, segment)
        while tables.bounded and branch > tables.threshold:
            gap = max(4 * (tables.threshold - best), 1e-3 * abs(best))  # 4x wider each time, or 0.1 % of it
            tables = tables.with_threshold(best + gap if gap < abs(best) else np.inf).extended(filler, lo, hi)
            best, branch = tables.through_avoiding(bar, segment)
            if tables.threshold >= enough:
                break
        return tables

    def path_through(self, filler: "Filler", bar: int, segment: int) -> np.ndarray:
        """[n] the run's cheapest path with ``segment`` at ``bar`` (the tables extended through it)."""
        i, n = bar - self.first, len(self.nodes)
        path = np.empty(n, int)
        path[i] = segment
        for j in range(i, 0, -1):
            path[j - 1] = filler.predecessor(filler.relaxer, self.arrive[j - 1], self.nodes[j - 1], path[j],
                                             self.arrive[j][path[j]])
        reverse = filler.reverse_relaxer()
        for j in range(i, n - 1):
            path[j + 1] = filler.predecessor(reverse, self.leave_at(j + 1), self.nodes[j + 1], path[j],
                                             self.leave_at(j)[path[j]])
        return path

    def best_avoiding(self, filler: "Filler", bar: int, segment: int) -> np.ndarray | None:
        """The run's cheapest path that does not put ``segment`` on ``bar`` (None if there is none;
        the tables must be ``extended`` through ``bar``)."""
        tables = self.exact_avoiding(filler, bar, segment, bar, bar)
        through = tables.through(bar)
        through[segment] = np.inf
        b = int(np.argmin(through))
        return tables.path_through(filler, bar, b) if np.isfinite(through[b]) else None


def ascending_start(values: np.ndarray, n: int) -> np.ndarray:
    """The start of ``np.argsort(values, kind="stable")`` [>= min(n, M)]: every index whose value
    is at most the n-th smallest, in that order, the rest left unsorted (a partition and a sort
    of about n, not of M)."""
    if n >= len(values):
        return np.argsort(values, kind="stable")
    head = np.flatnonzero(values <= np.partition(values, n - 1)[n - 1])
    return head[np.argsort(values[head], kind="stable")]


def ranked_path_cost(start: np.ndarray, ahead: np.ndarray, nodes: list[np.ndarray], lower: list[np.ndarray],
                     step: LayerRelaxer) -> tuple[float, np.ndarray]:
    """The exact cost of one feasible path (an upper bound on the optimum), and the path [n] in
    walking order: the segment of least ``start`` + ``ahead`` first, then at each later bar the
    segment of least estimated join + node cost + lower bound on the rest, costed with its exact joins.

    start, ahead : [M] the cost up to the walk's first bar, and a lower bound on the rest after it
    nodes, lower : rows [M] for each later bar: node cost and a lower bound on the rest after it
        (the last row: the exact cost of the rest)
    step : the layer step in the walk's direction; a join is estimated by its listed cost, or by
        the k-th listed join out of its source when it is not listed
    """
    g, beta = step.graph, step.beta
    path = [int(np.argmin(start + ahead))]
    for node, low in zip(nodes, lower):
        m = path[-1]
        w = np.full(len(node), step.first.floor_out[m], np.float32)
        w[g.succ[m, :g.k]] = beta * g.succ_cost[m, :g.k]
        w[m] = np.inf
        path.append(int(np.argmin(w + node + low)))
    path = np.array(path)
    joins = beta * g.pair_costs(path[:-1], path[1:]).astype(float)
    joins[path[:-1] == path[1:]] = np.inf
    on_path = sum(float(node[m]) for node, m in zip(nodes, path[1:]))
    return float(start[path[0]]) + float(joins.sum()) + on_path + float(lower[-1][path[-1]]), path


def repetition_violation(segments: np.ndarray, pinned: set[int], source: np.ndarray, window: int,
                         run: int, every_choice: bool = False):
    """The first break of the repetition rule as (bar, segment) to move, or None.

    The rule: no segment twice within ``window`` bars, and no run of ``run``
    consecutive source bars (one dance, bars b, b + 1, ...; ``source`` [M, 2] is
    each segment's (dance, bar)) played twice in the dance. The bar to move is
    the later free one; repeats between pinned bars are the user's choice. With
    ``every_choice``, the list of every free (bar, segment) whose change would
    mend this break.
    """
    # over Python lists: a song's few dozen bars cost less so than in many small array calls
    bars = np.asarray(segments).tolist()

    def choices(candidates):
        found = [(q, bars[q]) for q in candidates if q not in pinned]
        return found if every_choice else found[0]
    last: dict[int, int] = {}
    for q, m in enumerate(bars):
        p = last.get(m)
        if p is not None and q - p < window and (q not in pinned or p not in pinned):
            return choices((q, p))
        last[m] = q
    if run < 2 or len(bars) < run:
        return None
    src = source[np.asarray(segments)]
    follows = (src[1:, 0] == src[:-1, 0]) & (src[1:, 1] == src[:-1, 1] + 1)  # bar q + 1 continues bar q
    breaks = np.concatenate(([0], np.cumsum(~follows)))  # breaks[q]: bars up to q that do not continue the one before
    played: dict[tuple, int] = {}
    for t in np.flatnonzero(breaks[run - 1:] == breaks[:1 - run]).tolist():  # bars t..t + run - 1 one source run
        first = played.setdefault(tuple(bars[t:t + run]), t)  # the first start of the same source run
        twice = list(range(t + run - 1, t - 1, -1)) + list(range(first + run - 1, first - 1, -1))
        if first <= t - run and any(q not in pinned for q in twice):
            return choices(twice)
    return None


def repeats_a_run_at(segments: np.ndarray, q: int, source: np.ndarray, run: int) -> bool:
    """Whether a run of ``run`` consecutive source bars through bar q is played again elsewhere in
    the dance (the second part of the rule of ``repetition_violation``)."""
    if run < 2 or len(segments) < run:
        return False
    src = source[segments]
    follows = (src[1:, 0] == src[:-1, 0]) & (src[1:, 1] == src[:-1, 1] + 1)
    windows = np.lib.stride_tricks.sliding_window_view(segments, run)  # [K - run + 1, run]
    is_run = np.lib.stride_tricks.sliding_window_view(follows, run - 1).all(axis=1)
    starts = np.arange(len(windows))
    for t in range(max(0, q - run + 1), min(q, len(windows) - 1) + 1):
        if is_run[t] and ((windows == windows[t]).all(axis=1) & is_run & (np.abs(starts - t) >= run)).any():
            return True
    return False


def brute_force(filler: Filler, pins: dict[int, int]) -> float:
    """The least cost over every sequence that keeps the pins and the repetition rule, by
    enumeration (M^K sequences: a reference for small cases only)."""
    import itertools
    K, M = filler.node.shape
    source = filler._source_order()
    best = np.inf
    for combo in itertools.product(range(M), repeat=K):
        if any(combo[q] != m for q, m in pins.items()):
            continue
        segments = np.array(combo)
        if repetition_violation(segments, set(pins), source, filler.repeat_window, filler.repeat_run):
            continue
        best = min(best, filler.plan_of(segments, set(pins)).total_cost)
    return best


def layered_shortest_path(node: list[np.ndarray], edge: list[np.ndarray]) -> tuple[list[int], float]:
    """The cheapest choice of one node per layer, exactly (dynamic programming).

    node : K arrays [n_k], the cost of each candidate of layer k
    edge : K - 1 arrays [n_k, n_{k+1}], the cost of going from a candidate of layer k to one of k + 1

    Returns the chosen index per layer and the total cost (inf when no finite path exists).
    """
    cost = np.asarray(node[0], float)
    back = []
    for k in range(1, len(node)):
        total = cost[:, None] + edge[k - 1]
        arg = np.argmin(total, axis=0)
        back.append(arg)
        cost = total[arg, np.arange(total.shape[1])] + node[k]
    path = [int(np.argmin(cost))]
    best = float(cost[path[0]])
    for arg in reversed(back):
        path.append(int(arg[path[-1]]))
    return path[::-1], best
