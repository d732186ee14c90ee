"""The sparse transition graph: each segment's cheapest successors and predecessors by C_connect.

A library of M segments has M^2 joins, too many to hold once M reaches tens of
thousands (20,000 segments: 1.6 GB as float32). The fill needs far fewer: at a
join into segment B, the cheapest way in is almost always from one of B's
cheapest predecessors. The graph keeps, per segment, its DEEP_K cheapest
successors and predecessors (computed once per library in row blocks on every
core, kept in the content-keyed cache), and ``LayerRelaxer`` turns them into an
exact step of the fill's dynamic programme:

    best(B) = min_A cost(A) + beta C(A, B)

is first taken over B's listed in-edges (its k cheapest predecessors and every A
listing B among its k cheapest successors). Any join left out lists neither end, so

    C(A, B) >= max(floor_in(B), floor_out(A))

with floor_in(B) the k-th cheapest join into B and floor_out(A) the k-th
cheapest out of A. The least cost over unlisted joins is therefore at least
min_A cost(A) + beta max(floor_in(B), floor_out(A)), which sorting A by
floor_out turns into one prefix and one suffix minimum per layer. Where the
listed minimum does not beat that bound, the same is done with the deep lists,
and last the exact join is computed for every pair (A, B) whose bound is not
above B's best so far, so every step is exact.

The same lists bound a step from both sides without any exact join (``lower``,
``listed``), which is what a bounded run of ``core.fill`` needs: when every join
is about as good as any other, the floors prove little and the third stage would
compute millions of joins; a limit per segment (``within``) then lets a step
compute only the segments a path under the run's threshold can pass through. Such a
run's rows are finite for a few dozen segments only, so its steps read forward, along
those segments' successor lists, rather than along every target's list.
"""
from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import cache, kernels
from .errors import Cancelled
from .connect import EPS, STILL, connect_cost_matrix_units, connect_cost_units, unit_vectors
from .motion.features import LINK_WEIGHTS

GRAPH_VERSION = b"transitions-3"  # 2: successor lists as deep as predecessor lists; 3: key without k
# of the arrays cached beside a graph (``TransitionGraph._derived``); 2: whole lists only; 3: raw .npy,
# indices as the gathers take them, the own lists too
GROUPED_VERSION = 3
DEEP_K = 256  # joins kept per segment each way, for the steps the first k do not prove
ROWS_PER_BLOCK = 128  # rows of C_connect computed and reduced at a time, per worker
PAIRS_PER_BLOCK = 2048  # exact joins computed at a time
PAIR_CHUNK = 1 << 22  # candidate joins tested at a time by the last stage of a layer step
# the work of a layer step, counted in listed joins read by its first stage (about 2.5 ns each on
# this machine): a step's fixed cost, a join read by the second stage, an exact join of the third
WORK_PER_STEP, WORK_PER_DEEP_JOIN, WORK_PER_PAIR = 20_000, 3, 400
# the fixed cost of a step ``within`` a limit: its few segments are read by a dozen more array
# operations of their own (about 0.2 ms, measured in the repetition search of a 2,000-segment session)
WORK_PER_BOUNDED_STEP = 100_000
# a successor-list join a step from a row of few finite entries reads forward (``LayerRelaxer._pushed``:
# scattered into the row, so dearer than a join read in order); its fixed cost is a bounded step's
WORK_PER_PUSHED_JOIN = 3
# a layer stage reading more listed joins than this reads them on every core (smaller gathers ran
# slower split over two threads: they are bound by the memory both cores share)
PARALLEL_JOINS = 1 << 21
# the compiled loops compute rather than wait on memory, so they gain on two cores from far fewer
# joins: past a thread's hand-off (about 60 us here, some 100,000 joins of theirs)
PARALLEL_COMPILED_JOINS = 1 << 18
# a lower-bound row reads every own-list join out of this share of its cheapest sources first:
# the lists then stop at the first join that even the dearest of the rest cannot lower (on real
# capture a row reads about 14 of a segment's 256 and pushes about 12 a segment, against 100 to
# 250 read stopping at the cheapest source's cost; a share of 2 % or 10 % read more in all)
PUSHED_SHARE = 1 / 20
CORES = os.cpu_count() or 1  # asked once: the call takes tens of microseconds on some machines
log = logging.getLogger("choreo")
_step_pool: ThreadPoolExecutor | None = None
_chain_thread: ThreadPoolExecutor | None = None


class ExactJoinsDeferred(Exception):
    """A layer step asked to ``defer`` found its exact joins would cost more than the rest of it.

    ``row`` [M]: the step's row when it gave up, an upper bound on the exact one (the least over
    every listed join and the exact joins computed by then), equal to it wherever the lists prove it.
    """

    def __init__(self, row: np.ndarray | None = None) -> None:
        super().__init__()
        self.row = row


def least_per_group(cost: np.ndarray, src: np.ndarray, weight: np.ndarray, starts: np.ndarray,
                    edges: np.ndarray | None = None) -> np.ndarray:
    """min over the joins e of each group of cost[src[e]] + weight[e].

    Groups are consecutive runs of ``edges`` (all of src's entries when None), none empty,
    beginning at ``starts`` [G]. Long inputs are split at group boundaries over every core
    (numpy releases the interpreter lock while it gathers and reduces).
    """
    n = len(src) if edges is None else len(edges)
    G = len(starts)
    out = np.empty(G, np.float32) if edges is None and kernels.loaded() else None

    def part(g0: int, g1: int) -> np.ndarray:
        if out is not None and kernels.least_per_group_rows(cost, src, weight, starts, out, g0, g1):
            return out[g0:g1]
        a, b = int(starts[g0]), int(starts[g1]) if g1 < G else n
        if edges is None:
            s, w = src[a:b], weight[a:b]
        else:
            s, w = np.take(src, edges[a:b]), np.take(weight, edges[a:b])
        # ``take`` gathers a third faster than indexing with an array (numpy 2.4)
        return np.minimum.reduceat(np.take(cost, s) + w, starts[g0:g1] - a)

    if G == 0:
        return np.empty(0, np.float32)
    if n < (PARALLEL_JOINS if out is None else PARALLEL_COMPILED_JOINS) or CORES == 1:
        return part(0, G)
    cuts = np.unique(np.searchsorted(starts, np.arange(1, CORES) * (n / CORES)))
    bounds = [0, *(int(c) for c in cuts if 0 < c < G), G]
    return np.concatenate(list(step_pool().map(part, bounds[:-1], bounds[1:])))


def least_per_row(cost: np.ndarray, src: np.ndarray, weight: np.ndarray, start: np.ndarray | None = None):
    """min over j of cost[src[b, j]] + weight[b, j] for each row b of src, weight [G, n] (with
    ``start`` [G], the least of start[b] and that); long inputs split by rows over every core."""
    def part(r0: int, r1: int) -> np.ndarray:
        rows = np.min(np.take(cost, src[r0:r1]) + weight[r0:r1], axis=1, initial=np.inf)
        return rows if start is None else np.minimum(rows, start[r0:r1], out=rows)

    if src.size < PARALLEL_JOINS or CORES == 1:
        return part(0, len(src))
    cuts = [len(src) * i // CORES for i in range(CORES + 1)]
    return np.concatenate(list(step_pool().map(part, cuts[:-1], cuts[1:])))


def least_into(cost: np.ndarray, src: np.ndarray, weight: np.ndarray, places: tuple[int, int],
               targets: np.ndarray, extras: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None):
    """[T] min over j in ``places`` of cost[src[b, j]] + weight[b, j] and over the ``extras`` joins
    into b (``kernels.least_into_targets``), for each b of ``targets``, split by targets over every
    core when long; None until the compiled loop is loaded."""
    if not kernels.loaded():
        return None
    row = np.empty(len(targets), np.float32)
    targets = np.asarray(targets, np.intp)  # the types the loop was compiled for

    def part(t0: int, t1: int) -> None:
        kernels.least_into_targets(cost, src, weight, places, extras, targets, row, t0, t1)

    n = len(targets)
    if n * (places[1] - places[0]) < PARALLEL_COMPILED_JOINS or CORES == 1:
        part(0, n)
        return row
    cuts = [n * i // CORES for i in range(CORES + 1)]
    parts = [step_pool().submit(part, a, b) for a, b in zip(cuts[1:-1], cuts[2:])]
    part(cuts[0], cuts[1])
    for p in parts:
        p.result()
    return row


def step_pool() -> ThreadPoolExecutor:
    """The threads, one per core, that long layer stages are split over (made once)."""
    global _step_pool
    if _step_pool is None:
        _step_pool = ThreadPoolExecutor(CORES, thread_name_prefix="choreo-layer-step")
    return _step_pool


def chain_thread() -> ThreadPoolExecutor:
    """The thread a bounded run's listed chain is made on (``LayerRelaxer.bound_chains``), made
    once: not one of ``step_pool``'s, which its rows' long stages are split over (a task of that
    pool waiting on others of it could wait for good)."""
    global _chain_thread
    if _chain_thread is None:
        _chain_thread = ThreadPoolExecutor(1, thread_name_prefix="choreo-bound-chain")
    return _chain_thread


def layer_k(n_segments: int) -> int:
    """Joins per segment each layer step reads first: 32, growing with the library to 128 at
    19,200 segments (the bigger the library, the more joins into a segment are nearly as cheap
    as its cheapest; measured by ``benchmarks/bench_engine.py``)."""
    return int(np.clip(n_segments // 150, 32, 128))


class FeatureCosts:
    """Exact C_connect computed from a library's ``SegmentFeatures`` on demand."""

    def __init__(self, f) -> None:
        self.f = f
        self._units = None

    def units(self) -> list[np.ndarray]:
        """The join directions exit_dir, exit_rate, entry_dir, entry_rate normalised, in memory,
        made once for every later pair and block."""
        if self._units is None:
            self._units = [unit_vectors(np.array(x, float)) for x in (self.f.exit_dir, self.f.exit_rate,
                                                                      self.f.entry_dir, self.f.entry_rate)]
        return self._units

    def pairs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """C_connect [n] of the index pairs (a[i], b[i]), PAIRS_PER_BLOCK at a time (their
        temporaries stay in the processor's cache)."""
        x, ra, e, rb = self.units()
        out = np.empty(len(a), np.float32)
        if kernels.loaded():
            a, b = np.asarray(a, np.intp), np.asarray(b, np.intp)

        def blocks(first: int, last: int) -> None:
            if kernels.join_costs([x, ra, e, rb], a, b, LINK_WEIGHTS, STILL, EPS, out, first, last):
                return
            for i in range(first, last, PAIRS_PER_BLOCK):
                j = min(i + PAIRS_PER_BLOCK, last)
                out[i:j] = connect_cost_units(x[a[i:j]], ra[a[i:j]], e[b[i:j]], rb[b[i:j]])

        if len(a) < CORES * 8 * PAIRS_PER_BLOCK:
            blocks(0, len(a))
        else:  # on every core: numpy releases the interpreter lock in its loops
            cuts = [len(a) * i // CORES for i in range(CORES + 1)]
            list(step_pool().map(blocks, cuts[:-1], cuts[1:]))
        return out

    def block(self, rows: np.ndarray | slice, cols: np.ndarray | slice) -> np.ndarray:
        """C_connect [len(rows), len(cols)] from segments ``rows`` into segments ``cols``."""
        x, ra, e, rb = self.units()
        return connect_cost_matrix_units(x[rows], ra[rows], e[cols], rb[cols])


class MatrixCosts:
    """Exact C_connect from a dense matrix [M, M] (small libraries; costs set by hand in tests)."""

    def __init__(self, C: np.ndarray) -> None:
        self.C = np.asarray(C, np.float32)

    def pairs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.C[a, b]

    def block(self, rows: np.ndarray | slice, cols: np.ndarray | slice) -> np.ndarray:
        return self.C[rows][:, cols]


class ReversedCosts:
    """C_connect with its ends swapped: C'(A, B) = C(B, A), for dynamic programmes run backwards."""

    def __init__(self, costs) -> None:
        self.costs = costs

    def pairs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.costs.pairs(b, a)

    def block(self, rows: np.ndarray | slice, cols: np.ndarray | slice) -> np.ndarray:
        return self.costs.block(cols, rows).T


@dataclass
class TransitionGraph:
    """The cheapest joins out of and into every segment.

    succ, succ_cost : [M, deep] segments following A, cheapest first, and C_connect(A, succ)
    pred, pred_cost : [M, deep] segments preceding B, cheapest first, and C_connect(pred, B)
    k : how many of them every layer step reads (the rest serve the steps those do not prove)
    costs : the exact C_connect of any join (``FeatureCosts`` or ``MatrixCosts``), for the fall-back
    complete : every join is listed (deep = M - 1)
    """

    succ: np.ndarray
    succ_cost: np.ndarray
    pred: np.ndarray
    pred_cost: np.ndarray
    k: int
    costs: FeatureCosts | MatrixCosts | ReversedCosts = field(repr=False)
    complete: bool = False
    key: str | None = None  # its key in the content-keyed cache, which then keeps its grouped joins too
    _in_edges: dict = field(default_factory=dict, repr=False, compare=False)  # derived structures, made once

    @property
    def n_segments(self) -> int:
        return len(self.succ)

    def reversed(self) -> "TransitionGraph":
        """The graph of every join run backwards (successors become predecessors); made once."""
        if "reversed" not in self._in_edges:
            self._in_edges["reversed"] = TransitionGraph(
                self.pred, self.pred_cost, self.succ, self.succ_cost, self.k, ReversedCosts(self.costs),
                self.complete, None if self.key is None else f"{self.key}-reversed")
        return self._in_edges["reversed"]

    def in_edges(self, depth: int, own: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joins listed at ``depth`` grouped by the segment they enter: src [E] (intp, as the
        layer steps gather with it), starts [M + 1] (B's joins are src[starts[B]:starts[B + 1]]:
        its own list, cheapest first, then the A listing B that B's list lacks; without ``own``,
        only those A, none for some B) and C_connect [E] (``_derived``: grouping millions of
        joins takes longer than reading them)."""
        return self._derived(f"in-{depth}{'' if own else '-extra'}", ("src", "starts", "cost"),
                             lambda: self._grouped(depth, own),
                             lambda src, starts, cost: len(starts) == self.n_segments + 1
                             and len(src) == len(cost) == starts[-1] and src.dtype == np.intp)

    def own_lists(self, depth: int) -> tuple[np.ndarray, np.ndarray]:
        """Each segment's own list of predecessors at ``depth`` as a row of src [M, depth] (intp), and
        which of each A's ``depth`` cheapest successors B are joins B's own list lacks, extra [M, depth]
        bool (``_derived``)."""
        M = self.n_segments

        def make() -> tuple[np.ndarray, np.ndarray]:
            into = np.take(np.ascontiguousarray(self.pred_cost[:, depth - 1]), self.succ[:, :depth])
            return np.ascontiguousarray(self.pred[:, :depth], np.intp), self.succ_cost[:, :depth] >= into
        return self._derived(f"own-{depth}", ("src", "extra"), make,
                             lambda src, extra: src.shape == extra.shape == (M, depth) and src.dtype == np.intp)

    def own_by_source(self, depth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joins of the own lists of ``own_lists(depth)`` grouped by source: starts [M + 1],
        then of each A from starts[A] to starts[A + 1] the B whose list holds A (target, int32,
        ascending) and C_connect(A, B) (``_derived``)."""
        M = self.n_segments

        def make() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            src = self.pred[:, :depth].ravel()
            # numpy sorts 16-bit integers stably by radix, in linear time: five times faster
            place = np.argsort(src.astype(np.uint16) if M <= 1 << 16 else src, kind="stable")
            starts = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=M))]).astype(np.intp)
            return starts, (place // depth).astype(np.int32), np.take(self.pred_cost[:, :depth].ravel(), place)
        return self._derived(f"own-by-source-{depth}", ("starts", "target", "cost"), make,
                             lambda starts, target, cost: len(starts) == M + 1
                             and len(target) == len(cost) == M * depth == starts[-1]
                             and starts.dtype == np.intp and target.dtype == np.int32)

    def _derived(self, name: str, fields: tuple[str, ...], make: Callable[[], tuple], valid: Callable[..., bool]):
        """The arrays ``make()`` derives from the graph (named ``fields``), made once per graph; a
        cached graph keeps them in the cache beside it (``cache.save_raw_arrays``: read as they are
        used, where reading a zip and converting its arrays took 1 s of opening 19,000 segments),
        made again where ``valid`` finds them damaged."""
        made = self._in_edges.get(name)
        if made is not None:
            return made
        key = None if self.key is None else f"{self.key}-{name}-{GROUPED_VERSION}"
        stored = None if key is None else cache.load_raw_arrays("transitions", key)
        if stored is not None and all(n in stored for n in fields) and valid(*(stored[n] for n in fields)):
            made = tuple(stored[n] for n in fields)
        else:
            if stored is not None:
                log.warning("the cached %s of transition graph %s are damaged; making them again", name, key[:12])
            elif key is not None:  # a new graph, or one cached before this version
                log.info("making the %s of transition graph %s (kept in the cache)", name, key[:12])
            made = make()
            if key is not None:
                cache.save_raw_arrays("transitions", key, dict(zip(fields, made)))
                for old in (cache.cache_dir() / "transitions").glob(f"{self.key}-{name}-*.npz"):
                    old.unlink(missing_ok=True)  # an earlier version's (zipped) copy: never read again
        self._in_edges[name] = made
        return made

    def _grouped(self, depth: int, own: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``in_edges`` computed."""
        M = self.n_segments
        src = np.repeat(np.arange(M, dtype=np.intp), depth)
        dst, cost = self.succ[:, :depth].ravel(), self.succ_cost[:, :depth].ravel()
        # a join cheaper than B's depth-th predecessor is in B's own list already
        extra = cost >= self.pred_cost[dst, depth - 1]
        src, dst, cost = src[extra], dst[extra], cost[extra]
        # a stable sort by B; on 16-bit keys numpy sorts by radix, in linear time
        order = np.argsort(dst.astype(np.uint16) if M <= 1 << 16 else dst, kind="stable")
        src, dst, cost = src[order], dst[order], cost[order]
        counts = np.bincount(dst, minlength=M)
        starts = np.zeros(M + 1, np.int64)
        if not own:
            np.cumsum(counts, out=starts[1:])
            return src, starts, cost
        np.cumsum(depth + counts, out=starts[1:])
        lists = (starts[:-1, None] + np.arange(depth)).ravel()
        rank = np.arange(len(dst)) - (np.cumsum(counts) - counts)[dst]  # place within B's extra joins
        at = starts[dst] + depth + rank
        all_src = np.empty(starts[-1], np.intp)
        all_cost = np.empty(starts[-1], np.float32)
        all_src[lists], all_cost[lists] = self.pred[:, :depth].ravel(), self.pred_cost[:, :depth].ravel()
        all_src[at], all_cost[at] = src, cost
        return all_src, starts, all_cost

    def row(self, a: int) -> np.ndarray:
        """C_connect [M] out of segment a into every segment (exact; as pairs, which a single
        row's matrix products take longer over: 1.7 against 2.9 ms at 2,250 segments)."""
        every = np.arange(self.n_segments)
        return self.costs.pairs(np.full_like(every, a), every)

    def column(self, b: int) -> np.ndarray:
        """C_connect [M] into segment b from every segment (exact)."""
        every = np.arange(self.n_segments)
        return self.costs.pairs(every, np.full_like(every, b))

    def pair_costs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """C_connect [n] of the joins (a[i], b[i]) (exact)."""
        return self.costs.pairs(np.asarray(a, int), np.asarray(b, int))


def graph_from_matrix(C: np.ndarray, k: int | None = None, deep: int = DEEP_K) -> TransitionGraph:
    """The graph of a dense C_connect [M, M] (small libraries, and tests that set costs by hand)."""
    C = np.asarray(C, np.float32)
    M = len(C)
    k = min(k or layer_k(M), M - 1)
    deep = min(max(deep, k), M - 1)
    off = C.copy()
    np.fill_diagonal(off, np.inf)
    succ = np.argsort(off, axis=1, kind="stable")[:, :deep]
    pred = np.argsort(off, axis=0, kind="stable")[:deep].T
    return TransitionGraph(succ.astype(np.int32), np.take_along_axis(off, succ, 1), pred.astype(np.int32),
                           np.take_along_axis(off.T, pred, 1), k, MatrixCosts(C), complete=deep == M - 1)


def build_graph(f, k: int | None = None, deep: int = DEEP_K, progress: Callable[[float, str], None] | None = None,
                cancelled: Callable[[], bool] | None = None, workers: int | None = None) -> TransitionGraph:
    """The transition graph of library features ``f`` (``core.library.SegmentFeatures``).

    C_connect is computed in blocks of ROWS_PER_BLOCK rows, never whole; each
    block gives its rows' successors directly and is merged into the running
    ``deep`` best predecessors of every column. Blocks run on ``workers`` threads (all
    cores by default: numpy releases the interpreter lock in its array loops).
    """
    M = len(f.duration)
    k = min(k or layer_k(M), M - 1)
    deep = min(max(deep, k), M - 1)
    starts = list(range(0, M, ROWS_PER_BLOCK))
    succ = np.empty((M, deep), np.int32)
    succ_cost = np.empty((M, deep), np.float32)
    pred = np.zeros((deep, M), np.int32)
    pred_cost = np.full((deep, M), np.inf, np.float32)

    costs = FeatureCosts(f)

    def block(a0: int) -> tuple[int, np.ndarray]:
        C = costs.block(slice(a0, min(a0 + ROWS_PER_BLOCK, M)), slice(None))
        n = len(C)
        C[np.arange(n), a0 + np.arange(n)] = np.inf  # a segment never follows itself
        return a0, C

    report = progress or (lambda frac, msg: None)
    n_workers = workers or os.cpu_count() or 1
    with ThreadPoolExecutor(n_workers) as pool:
        pending = [pool.submit(block, a0) for a0 in starts[:2 * n_workers]]  # a bounded number in flight
        for done in range(len(starts)):
            a0, C = pending.pop(0).result()
            if done + len(pending) + 1 < len(starts):
                pending.append(pool.submit(block, starts[done + len(pending) + 1]))
            if cancelled is not None and cancelled():
                for p in pending:
                    p.cancel()
                raise Cancelled("building the transition graph was cancelled")
            n = len(C)
            rows = slice(a0, a0 + n)
            part = np.argpartition(C, deep - 1, axis=1)[:, :deep]
            cost = np.take_along_axis(C, part, 1)
            order = np.argsort(cost, axis=1, kind="stable")
            succ[rows] = np.take_along_axis(part, order, 1)
            succ_cost[rows] = np.take_along_axis(cost, order, 1)
            stack = np.concatenate([pred_cost, C])
            srcs = np.concatenate([pred, np.broadcast_to(np.arange(a0, a0 + n, dtype=np.int32)[:, None], (n, M))])
            keep = np.argpartition(stack, deep - 1, axis=0)[:deep]
            pred_cost = np.take_along_axis(stack, keep, 0)
            pred = np.take_along_axis(srcs, keep, 0)
            report((done + 1) / len(starts), f"transitions: {min(a0 + n, M):,} of {M:,} segments")
    order = np.argsort(pred_cost, axis=0, kind="stable")
    pred = np.take_along_axis(pred, order, 0).T.copy()
    pred_cost = np.take_along_axis(pred_cost, order, 0).T.copy()
    return TransitionGraph(succ, succ_cost, pred, pred_cost, k, costs, complete=deep == M - 1)


def graph_key(f, deep: int) -> str:
    """The cache key of a library's graph: its join features and list length."""
    parts = [GRAPH_VERSION, str(deep).encode()]
    parts += [np.ascontiguousarray(a, np.float64).tobytes() for a in (f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate)]
    return cache.content_key(*parts)


def cached_graph(f, k: int | None = None, deep: int = DEEP_K, progress: Callable[[float, str], None] | None = None,
                 cancelled: Callable[[], bool] | None = None) -> TransitionGraph:
    """``build_graph`` through the content-keyed cache (a changed library has another key)."""
    M = len(f.duration)
    k = min(k or layer_k(M), M - 1)
    deep = min(max(deep, k), M - 1)
    key = graph_key(f, deep)
    arrays = cache.load_arrays("transitions", key)
    names = ("succ", "succ_cost", "pred", "pred_cost")
    if arrays is not None:
        if all(n in arrays and arrays[n].shape == (M, deep) for n in names):
            return TransitionGraph(*(arrays[n] for n in names), k, FeatureCosts(f), complete=deep == M - 1, key=key)
        log.warning("the cached transition graph %s is damaged; computing it again", key[:12])
    graph = build_graph(f, k, deep, progress, cancelled)
    cache.save_arrays("transitions", key, {n: getattr(graph, n) for n in names}, compress=False)
    graph.key = key
    return graph


def library_graph(lib, progress: Callable[[float, str], None] | None = None,
                  cancelled: Callable[[], bool] | None = None) -> TransitionGraph:
    """The transition graph of a library, computed once per library object (through the cache)."""
    graph = getattr(lib, "_transition_graph", None)
    if graph is None:
        graph = cached_graph(lib.features, progress=progress, cancelled=cancelled)
        lib._transition_graph = graph
    return graph


class ListedJoins:
    """The joins a transition graph lists at one depth, as a layer step reads them, for one beta.

    In-edges of B: its ``depth`` cheapest predecessors and every A listing B among its ``depth``
    cheapest successors, once each, grouped by B (``TransitionGraph.in_edges``). A join left out
    lists neither end, so w(A, B) >= max(floor_in(B), floor_out(A)), the depth-th cheapest join
    into B and out of A; sorting A by floor_out turns the least cost over left-out joins into one
    prefix and one suffix minimum per layer.
    """

    def __init__(self, graph: "TransitionGraph", depth: int, beta: float) -> None:
        M = graph.n_segments
        self._read(graph, depth, beta)
        self.complete = depth >= M - 1
        floor_in = (beta * graph.pred_cost[:, depth - 1]).astype(np.float32, copy=False)
        self.floor_out = (beta * graph.succ_cost[:, depth - 1]).astype(np.float32, copy=False)
        self.least_in = (beta * graph.pred_cost[:, 0]).astype(np.float32, copy=False)  # no join into B is cheaper
        self.floor_in = np.full(M, np.inf, np.float32) if self.complete else floor_in
        self.by_floor_out = np.argsort(self.floor_out, kind="stable")
        self.floor_out_sorted = self.floor_out[self.by_floor_out]
        # A with floor_out(A) <= floor_in(B) are bounded by floor_in(B), the others by their own floor
        self.split = np.searchsorted(self.floor_out_sorted, self.floor_in, side="right")

    def _read(self, graph: "TransitionGraph", depth: int, beta: float) -> None:
        """The listed joins, grouped by target (B's own list, then the A listing B it lacks)."""
        src, starts, cost = graph.in_edges(depth)
        self.starts = starts
        self.src = src  # intp: numpy gathers with int32 indices at half the speed
        self.weight = (beta * cost).astype(np.float32, copy=False)

    @property
    def n_joins(self) -> int:
        return len(self.src)

    def minimum(self, cost: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """The least cost[A] + w(A, B) over B's listed in-edges, for every B or for ``targets``."""
        if targets is None:
            return least_per_group(cost, self.src, self.weight, self.starts[:-1])
        lengths = self.lengths(targets)
        offsets = np.cumsum(lengths) - lengths
        edges = np.repeat(self.starts[targets] - offsets, lengths) + np.arange(lengths.sum())
        return least_per_group(cost, self.src, self.weight, offsets, edges)

    def lengths(self, targets: np.ndarray) -> np.ndarray:
        """The number of listed in-edges of each of ``targets``."""
        return self.starts[targets + 1] - self.starts[targets]

    def bound(self, cost: np.ndarray, targets: np.ndarray | None = None,
              sources: np.ndarray | None = None) -> np.ndarray:
        """A lower bound on cost[A] + w(A, B) over the joins into B that are not listed:
        min_A cost[A] + max(floor_in(B), floor_out(A)), for every B or for ``targets`` (``sources``:
        the A with finite cost, when known)."""
        if targets is not None:
            sources = np.flatnonzero(cost < np.inf) if sources is None else sources
            if len(sources) * len(targets) <= len(cost):  # a bounded run's row: directly, not sorted
                floors = np.maximum(self.floor_out[sources, None], self.floor_in[None, targets])
                return np.min(cost[sources, None] + floors, axis=0, initial=np.inf)
        compiled = kernels.unlisted_bound(cost, self.by_floor_out, self.floor_out_sorted, self.split, self.floor_in,
                                          targets)
        if compiled is not None:
            return compiled
        c = cost[self.by_floor_out]
        low = np.minimum.accumulate(c)  # min cost over A sorted below a split
        high = np.minimum.accumulate((c + self.floor_out_sorted)[::-1])[::-1]  # over A above it
        split, floor = (self.split, self.floor_in) if targets is None else (self.split[targets], self.floor_in[targets])
        below = np.where(split > 0, low[np.maximum(split - 1, 0)] + floor, np.inf)
        above = np.where(split < len(low), high[np.minimum(split, len(low) - 1)], np.inf)
        return np.minimum(below, above)

    def reaching(self, row: np.ndarray, node: np.ndarray, b: int, best: float) -> int | None:
        """A listed A with cost[A] + w(A, b) <= ``best``, or None; cost = row + node, read only
        at the A listed."""
        edges = slice(self.starts[b], self.starts[b + 1])
        src = self.src[edges]
        vals = row[src] + node[src] + self.weight[edges]
        i = int(np.argmin(vals))
        return int(src[i]) if vals[i] <= best else None


class DeepJoins(ListedJoins):
    """The deep lists (``ListedJoins`` at the graph's full depth), laid out for the steps that read
    them: each B's own list as a row of ``own`` [M, depth], the A listing B that it lacks
    (``extra``) grouped by B apart, so that

    - the second stage of a layer step reads a target's own list past the k the first stage read,
      and its extras;
    - a lower-bound row (``lower``) reads every own list but only the extras of the few sources
      that can lower it: an extra into B costs at least floor_in(B), B's own list lacking it, so
      a source A with cost[A] >= max_B low(B) - floor_in(B), low the row from the own lists and
      the bound alone, lowers no entry (in real fills about one source in a hundred, holding as
      few of the extras).
    """

    def _read(self, graph: "TransitionGraph", depth: int, beta: float) -> None:
        self.own_src, self.succ_extra = graph.own_lists(depth)
        self.own_weight = (beta * graph.pred_cost[:, :depth]).astype(np.float32, copy=False)
        self.extra_src, self.extra_starts, cost = graph.in_edges(depth, own=False)
        self.extra_weight = (beta * cost).astype(np.float32, copy=False)
        self.with_extras = np.flatnonzero(np.diff(self.extra_starts))  # B that any A lists without B listing it
        self._graph, self._beta, self._by_source = graph, beta, None
        # the successor lists, to read the extras forward from a few sources
        self.succ = graph.succ[:, :depth]
        self.succ_weight = (beta * graph.succ_cost[:, :depth]).astype(np.float32, copy=False)

    @property
    def n_joins(self) -> int:
        return self.own_src.size + len(self.extra_src)

    def own_by_source(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The own lists' joins grouped by source (``TransitionGraph.own_by_source``) with their
        weights (as ``own_weight``'s, to the bit): made when first asked."""
        if self._by_source is None:
            starts, target, cost = self._graph.own_by_source(self.own_src.shape[1])
            self._by_source = starts, target, (self._beta * cost).astype(np.float32, copy=False)
        return self._by_source

    def minimum(self, cost: np.ndarray, targets: np.ndarray, skip: int = 0) -> np.ndarray:
        """The least cost[A] + w(A, B) over the listed in-edges of each of ``targets``, less its
        ``skip`` cheapest predecessors (a shallower list's, read already)."""
        depth = self.own_src.shape[1]
        compiled = least_into(cost, self.own_src, self.own_weight, (skip, depth), targets,
                              (self.extra_src, self.extra_weight, self.extra_starts))
        if compiled is not None:
            return compiled
        best = self.own_minimum(cost, targets, slice(skip, None))
        n = self.extra_starts[targets + 1] - self.extra_starts[targets]
        some = np.flatnonzero(n)
        if len(some):
            n = n[some]
            offsets = np.cumsum(n) - n
            edges = np.repeat(self.extra_starts[targets[some]] - offsets, n) + np.arange(n.sum())
            extras = least_per_group(cost, self.extra_src, self.extra_weight, offsets, edges)
            best[some] = np.minimum(best[some], extras)
        return best

    def own_minimum(self, cost: np.ndarray, targets: np.ndarray, places: slice) -> np.ndarray:
        """The least cost[A] + w(A, B) over the ``places`` of each target's own list."""
        j0, j1, _ = places.indices(self.own_src.shape[1])
        compiled = least_into(cost, self.own_src, self.own_weight, (j0, j1), targets)
        if compiled is not None:
            return compiled
        return np.min(np.take(cost, self.own_src[targets, places]) + self.own_weight[targets, places], axis=1,
                      initial=np.inf)

    def lengths(self, targets: np.ndarray, skip: int = 0) -> np.ndarray:
        """The number of joins ``minimum(cost, targets, skip)`` reads for each target."""
        return self.own_src.shape[1] - skip + self.extra_starts[targets + 1] - self.extra_starts[targets]

    def lower(self, cost: np.ndarray) -> tuple[np.ndarray, int]:
        """[M] min over A of cost[A] + w(A, B) over every listed join into B and the bound over
        the rest, exactly as reading every listed join gives it; and the joins read."""
        if self.complete:
            return least_per_row(cost, self.own_src, self.own_weight), self.own_src.size
        if kernels.loaded():
            return self._compiled_lower(cost)
        # from the bound, which the own lists' joins past their first few rarely lower
        low = least_per_row(cost, self.own_src, self.own_weight, start=self.bound(cost))
        reach = np.max(low.astype(np.float64) - self.floor_in)  # float64: the differences exact
        sources = np.flatnonzero(cost < reach)
        if len(sources) * self.succ.shape[1] > len(self.extra_src):  # most would: by target
            extras = least_per_group(cost, self.extra_src, self.extra_weight, self.extra_starts[self.with_extras])
            low[self.with_extras] = np.minimum(low[self.with_extras], extras)
            return low, self.n_joins
        extra = self.succ_extra[sources]
        np.minimum.at(low, self.succ[sources][extra], (cost[sources, None] + self.succ_weight[sources])[extra])
        return low, self.own_src.size + WORK_PER_PUSHED_JOIN * extra.size

    def _compiled_lower(self, cost: np.ndarray) -> tuple[np.ndarray, int]:
        """``lower`` in one compiled call (``kernels.lower_bound_row``), which reads the own lists
        from the bound and the joins out of the cheapest PUSHED_SHARE of sources, on one core (a
        row split over two was no faster at 19,000 segments, slower at 2,000: the threads'
        hand-off outweighed the gain)."""
        n = min(int(PUSHED_SHARE * len(cost)), len(cost) - 1)
        low, pushed = kernels.lower_bound_row(
            cost, n, (self.by_floor_out, self.floor_out_sorted, self.split, self.floor_in), self.own_by_source(),
            (self.own_src, self.own_weight), (self.succ, self.succ_weight, self.succ_extra),
            (self.extra_src, self.extra_weight, self.extra_starts, self.with_extras))
        return low, self.n_joins if pushed < 0 else self.own_src.size + WORK_PER_PUSHED_JOIN * pushed

    def joins_into(self, cost: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """b's listed in-edges (its own list and the extras into it) as A, B and cost[A] + w(A, b)."""
        edges = slice(self.extra_starts[b], self.extra_starts[b + 1])
        src = np.concatenate([self.own_src[b], self.extra_src[edges]])
        return src, np.full(len(src), b), cost[src] + np.concatenate([self.own_weight[b], self.extra_weight[edges]])


@dataclass
class LayerRelaxer:
    """One exact step of the layered dynamic programme over a transition graph, for one beta.

    ``relax(cost)`` returns best [M] = min_A cost[A] + w(A, B), with w = beta
    C_connect in float32 (inf on A = B), as the dense programme finds it;
    ``predecessor`` the minimising A of one B. A step runs in stages, each only
    for the segments the one before left unproved: the graph's first k joins of
    every segment and the bound over the rest; the deep lists and their bound;
    last the exact joins of the pairs that bound does not exclude,
    cost[A] + max(floor_in(B), floor_out(A)) <= best(B) (typically tens of the
    M possible predecessors; every A where nothing is proved). ``deep`` and
    ``fallbacks`` count the (layer, B) steps that needed the second and the third
    stage, ``exact_pairs`` the joins the third evaluated; ``layers`` and
    ``fallback_layers`` the steps and those with any third stage; ``work`` all of
    it in first-stage joins read (WORK_PER_STEP and the like), ``exact_work`` the part of it
    the third stage's exact joins did; ``lower_rows`` counts the ``lower`` rows made.

    With ``within`` a step computes only what a bounded search needs (``core.fill``): B
    whose least cost is provably above within[B] come back as inf, and only B at or
    under it are made exact. ``lower(cost)`` and ``listed(cost)`` bound every entry of the
    step from below and above from the lists alone, with no exact join (the bounds such a
    search prunes with, and its threshold).
    """

    graph: TransitionGraph
    beta: float
    deep: int = 0
    fallbacks: int = 0
    exact_pairs: int = 0
    layers: int = 0
    fallback_layers: int = 0
    work: float = 0.0
    exact_work: float = 0.0
    lower_rows: int = 0

    def __post_init__(self) -> None:
        g = self.graph
        self.first = ListedJoins(g, g.k, self.beta)
        self._second: DeepJoins | None = None

    @property
    def second(self) -> "DeepJoins":
        """The deep lists, made when a step first needs them: the second stage reads a target's
        past its k cheapest predecessors (the first stage's; the A listing B among its k
        cheapest successors are read again, a few per target)."""
        if self._second is None:
            self._second = DeepJoins(self.graph, self.graph.pred.shape[1], self.beta)
        return self._second

    @property
    def n_edges(self) -> int:
        return self.first.n_joins

    def relax(self, cost: np.ndarray, needed: np.ndarray | None = None,
              within: np.ndarray | None = None, defer: bool = False, defer_over: float | None = None) -> np.ndarray:
        """best [M] = min_A cost[A] + w(A, B) for the layer costs ``cost`` [M]; with ``needed`` [M]
        bool, only those entries are exact (the others are the listed minimum, an upper bound: e.g.
        segments the next bar cannot use); with ``within`` [M], entries provably above it are inf
        and only those at or under it exact. With ``defer``, ExactJoinsDeferred is raised instead of
        a third stage once its exact joins would cost more than the rest of the step (the joins
        computed until then are work lost, at most that much; the exception holds the row so far);
        with ``defer_over``, once they would cost more than that much work.
        ``predecessor`` recovers the minimising A of one B."""
        cost = np.asarray(cost, np.float32)
        first = self.first
        start = self.work
        self.layers += 1
        if within is None:
            best = first.minimum(cost)
            self.work += WORK_PER_STEP + first.n_joins
            if first.complete:
                return best
            open_ = np.flatnonzero(best > first.bound(cost) if needed is None else (best > first.bound(cost)) & needed)
        else:
            sources = np.flatnonzero(cost < np.inf)
            if len(sources) * self.graph.succ.shape[1] <= first.n_joins:
                # the targets the sources' lists leave open: the first-list joins into them that a
                # source lists are in the row already, so only their own first lists are read
                best, targets = self._pushed(cost, sources, needed, within)
                if not len(targets):  # nine in ten bounded steps of a real-capture search
                    return best
                k = self.graph.k
                best[targets] = np.minimum(best[targets], self.second.own_minimum(cost, targets, slice(k)))
                self.work += k * len(targets)
            else:
                # no join into B is cheaper than its cheapest: most B of a bounded search are not read at all
                targets = np.flatnonzero(np.min(cost) + first.least_in <= within)
                if needed is not None:
                    targets = targets[needed[targets]]
                best = np.full(len(cost), np.inf, np.float32)
                best[targets] = first.minimum(cost, targets)
                self.work += WORK_PER_BOUNDED_STEP + int(first.lengths(targets).sum())
            if first.complete:
                best[targets[best[targets] > within[targets]]] = np.inf
                return best
            open_ = self._within(best, first.bound(cost, targets, sources), targets, within)
        if not len(open_):
            return best
        self.deep += len(open_)
        k = self.graph.k
        self.work += WORK_PER_DEEP_JOIN * int(self.second.lengths(open_, k).sum())
        best[open_] = np.minimum(best[open_], self.second.minimum(cost, open_, k))
        if self.second.complete:
            return best
        bound = self.second.bound(cost, open_, None if within is None else sources)
        open_ = open_[best[open_] > bound] if within is None else self._within(best, bound, open_, within)
        if len(open_):
            work = self.work
            limit = best[open_] if within is None else np.minimum(best[open_], within[open_])
            try:
                over = (work - start) if defer else defer_over
                for a, b, value in self._unexcluded(cost, open_, limit, over):
                    np.minimum.at(best, b, value)
            except ExactJoinsDeferred:
                raise ExactJoinsDeferred(best) from None
            finally:
                self.exact_work += self.work - work
            self.fallbacks += len(open_)  # a step that gave up computed no exact join: not counted
            self.fallback_layers += 1
            if within is not None:
                best[open_[best[open_] > within[open_]]] = np.inf
        return best

    def _pushed(self, cost: np.ndarray, sources: np.ndarray, needed: np.ndarray | None,
                within: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The first stage of ``relax(cost, needed, within)`` from a row whose only finite entries
        are ``sources`` (a bounded run's rows: a few dozen of thousands), read forward along the
        sources' deep successor lists rather than backward along every target's list.

        A join a source A does not list costs at least its deepest listed one, so no B is
        reached by one cheaper than c* = min_A cost[A] + w_deep(A): B whose listed least is at
        most c* is exact, B whose least and c* both pass within[B] are inf. Returns the row
        and the B left open (the later stages read their own lists).
        """
        g = self.graph
        self.work += WORK_PER_BOUNDED_STEP + WORK_PER_PUSHED_JOIN * len(sources) * g.succ.shape[1]
        # the same in one compiled loop where loaded (``core.kernels``): the numpy calls below cost
        # a step of a real-capture search about 20 us more
        pushed = kernels.pushed_row(cost, sources, g.succ, self.second.succ_weight, within, needed, g.complete)
        if pushed is not None:
            return pushed
        value = self.second.succ_weight[sources]  # [S, deep], a copy
        value += cost[sources, None]
        succ = g.succ[sources].ravel()
        best = np.full(len(cost), np.inf, np.float32)
        np.minimum.at(best, succ, value.ravel())
        # no join A leaves out is cheaper than its deepest listed one
        floor = float(value[:, -1].min()) if len(sources) and not g.complete else np.inf
        if floor > within.max():
            # every B not reached at most c* passes within (nine in ten bounded steps of a
            # real-capture search): only the listed joins' targets are read
            out = best[succ] > within[succ]
            if needed is not None:
                out |= ~needed[succ]
            best[succ[out]] = np.inf
            return best, succ[:0]
        keep = np.minimum(best, floor) <= within
        if needed is not None:
            keep &= needed
        best[~keep] = np.inf
        return best, np.flatnonzero(keep & (best > floor))

    @staticmethod
    def _within(best: np.ndarray, bound: np.ndarray, targets: np.ndarray, within: np.ndarray) -> np.ndarray:
        """The ``targets`` a stage leaves open under ``within``: those whose lower bound (the listed
        minimum or the bound over the rest) passes within become inf, the rest stay open where the
        listed minimum is above the bound."""
        listed = best[targets]
        beyond = np.minimum(listed, bound) > within[targets]
        best[targets[beyond]] = np.inf
        return targets[~beyond & (listed > bound)]

    def listed(self, cost: np.ndarray) -> np.ndarray:
        """[M] an upper bound on ``relax(cost)``: the least over B's first listed joins alone."""
        self.work += WORK_PER_STEP + self.first.n_joins
        return self.first.minimum(np.asarray(cost, np.float32))

    def bound_chains(self, start: np.ndarray, nodes: list[np.ndarray], low_known: list, high_known: list
                     ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """A bounded run's two chains of bound rows from one row ``start``: low[i] =
        lower(nodes[i] + low[i - 1]) and high[i] = listed(nodes[i] + high[i - 1]), low[-1] = high[-1] =
        start, a row given in ``low_known`` or ``high_known`` (None where not) taken as it is. The
        listed chain is made on another core while this thread makes the lower one: one hand-off
        for the chain (one for every row cost about what reading the rows side by side saved)."""
        def chain(step: Callable, known: list) -> list[np.ndarray]:
            rows, row = [], start
            for node, given in zip(nodes, known):
                row = given if given is not None else step(node + row)
                rows.append(row)
            return rows

        listed = lambda cost: self.first.minimum(np.asarray(cost, np.float32))  # its work counted below
        made = sum(k is None for k in high_known)
        self.work += made * (WORK_PER_STEP + self.first.n_joins)
        if CORES == 1 or not made or all(k is not None for k in low_known):
            return chain(self.lower, low_known), chain(listed, high_known)
        highs = chain_thread().submit(chain, listed, high_known)
        return chain(self.lower, low_known), highs.result()

    def lower(self, cost: np.ndarray) -> np.ndarray:
        """[M] a lower bound on ``relax(cost)``: the least over B's deep listed joins and the deep
        lists' bound over the rest (``DeepJoins.lower``; no exact join: the deep floors make bounds
        far tighter than the first lists', which a bounded search adds up over many bars)."""
        cost = np.asarray(cost, np.float32)
        self.lower_rows += 1
        if self.first.complete:
            self.work += WORK_PER_STEP + self.first.n_joins
            return self.first.minimum(cost)
        low, read = self.second.lower(cost)  # the deep lists hold the first
        self.work += WORK_PER_STEP + read
        return low

    def predecessor(self, row: np.ndarray, node: np.ndarray, b: int, best: float) -> int:
        """The A with cost[A] + w(A, b) = ``best`` (the value ``relax`` gave b from cost = ``row`` +
        ``node``, float32): from b's first listed joins when they reach it, else the least over
        its deep ones and the joins their bound does not exclude."""
        a = self.first.reaching(row, node, b, best)
        if a is not None or self.first.complete:
            return a
        cost = row + node
        listed = self.second.joins_into(cost, b)
        # a hair above best: the bound's floors and the exact joins round differently in float32
        found = [listed]
        if not self.second.complete:
            found += self._unexcluded(cost, np.array([b]), np.array([best * (1 + 1e-6) + 1e-30]))
        sources = np.concatenate([f[0] for f in found])
        values = np.concatenate([f[2] for f in found])
        return int(sources[np.argmin(values)])

    def _unexcluded(self, cost: np.ndarray, targets: np.ndarray, limit: np.ndarray, defer_over: float | None = None):
        """The joins (A, B) into ``targets`` that the deep bound does not put above ``limit``
        [len(targets)]: cost[A] + max(floor_in(B), floor_out(A)) <= limit(B). Yields index
        arrays A, B and cost[A] + w(A, B) (exact), at most about PAIR_CHUNK candidates at a time;
        raises ExactJoinsDeferred, before computing any, where the exact joins' work would pass
        ``defer_over`` (they are counted first: a step that gives up loses no exact join).
        """
        if defer_over is not None:
            # candidates in chunks about twice what may be computed, so that a step from a uniform
            # row (M^2 of them) gives up before it has built millions
            chunk, found = int(np.clip(2 * defer_over / WORK_PER_PAIR, 1024, PAIR_CHUNK)), 0
            for a, _ in self._candidates(cost, targets, limit, chunk):
                found += len(a)
                if WORK_PER_PAIR * found > defer_over:
                    raise ExactJoinsDeferred
        for a, b in self._candidates(cost, targets, limit, PAIR_CHUNK):
            w = (self.beta * self.graph.pair_costs(a, b)).astype(np.float32)
            w[a == b] = np.inf
            self.exact_pairs += len(a)
            self.work += WORK_PER_PAIR * len(a)
            yield a, b, cost[a] + w

    def _candidates(self, cost: np.ndarray, targets: np.ndarray, limit: np.ndarray, chunk: int):
        """The joins ``_unexcluded`` computes, as index arrays A, B of about ``chunk`` at a time.

        An A with floor_out(A) <= floor_in(B) needs cost[A] <= limit(B) - floor_in(B), the others
        cost[A] + floor_out(A) <= limit(B): each a prefix of the sources sorted by that value,
        so only those prefixes are read, not every (source, target) pair.
        """
        s = self.second
        floor_in = s.floor_in[targets]
        sources = np.flatnonzero(cost + np.maximum(s.floor_out, floor_in.min()) <= limit.max())
        reach = cost + s.floor_out
        # float32 rounding: the prefixes reach a hair further, and the exact test below decides
        generous = lambda v: np.where(np.isfinite(v), v + np.abs(v) * 1e-6 + 1e-30, v)
        for value, threshold, own_floor in ((cost, limit - floor_in, False), (reach, limit, True)):
            order = sources[np.argsort(value[sources], kind="stable")]
            counts = np.searchsorted(value[order], generous(threshold), side="right")
            ends = np.cumsum(counts)
            t0 = 0
            while t0 < len(targets):
                done = ends[t0 - 1] if t0 else 0
                t1 = max(t0 + 1, int(np.searchsorted(ends, done + chunk, side="right")))
                n = counts[t0:t1]
                ti = np.repeat(np.arange(t0, t1), n)
                a = order[np.arange(len(ti)) - np.repeat(ends[t0:t1] - n - done, n)]
                t0 = t1
                # each A once: from the first prefix where its floor is B's, from the second where it is its own
                ok = (s.floor_out[a] > floor_in[ti]) == own_floor
                ok &= cost[a] + np.maximum(floor_in[ti], s.floor_out[a]) <= limit[ti]
                yield a[ok], targets[ti[ok]]
