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
then with the exact rows of the layer's cheapest segments, and last with B's
exact column, so every step is exact.
"""
from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import cache
from .errors import Cancelled
from .connect import connect_cost_matrix, connect_cost_pairs

GRAPH_VERSION = b"transitions-3"  # 2: successor lists as deep as predecessor lists; 3: key without k
DEEP_K = 256  # joins kept per segment each way, for the steps the first k do not prove
ROWS_PER_BLOCK = 128  # rows of C_connect computed and reduced at a time, per worker
COLUMN_CACHE_BYTES = 128 << 20  # exact columns (and rows) kept, per cache
CHEAPEST = 32  # the segments of a layer whose exact rows are used when many steps are open
log = logging.getLogger("choreo")


def layer_k(n_segments: int) -> int:
    """Joins per segment each layer step reads first: 32, growing with the library to 128 at
    19,200 segments (the bigger the library, the more joins into a segment are nearly as cheap
    as its cheapest; measured by ``benchmarks/bench_engine.py``)."""
    return int(np.clip(n_segments // 150, 32, 128))



class FeatureCosts:
    """Exact C_connect computed from a library's ``SegmentFeatures`` on demand."""

    def __init__(self, f) -> None:
        self.f = f

    def pairs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """C_connect [n] of the index pairs (a[i], b[i])."""
        f = self.f
        return connect_cost_pairs(f.exit_dir[a], f.exit_rate[a], f.entry_dir[b], f.entry_rate[b]).astype(np.float32)

    def block(self, rows: np.ndarray | slice, cols: np.ndarray | slice) -> np.ndarray:
        """C_connect [len(rows), len(cols)] from segments ``rows`` into segments ``cols``."""
        f = self.f
        return connect_cost_matrix(f.exit_dir[rows], f.exit_rate[rows], f.entry_dir[cols], f.entry_rate[cols])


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
    _in_edges: dict = field(default_factory=dict, repr=False, compare=False)  # derived structures, made once

    @property
    def n_segments(self) -> int:
        return len(self.succ)

    def reversed(self) -> "TransitionGraph":
        """The graph of every join run backwards (successors become predecessors); made once."""
        if "reversed" not in self._in_edges:
            self._in_edges["reversed"] = TransitionGraph(self.pred, self.pred_cost, self.succ, self.succ_cost,
                                                         self.k, ReversedCosts(self.costs), self.complete)
        return self._in_edges["reversed"]

    def in_edges(self, depth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joins listed at ``depth`` grouped by the segment they enter: src [E], starts [M + 1]
        (B's joins are src[starts[B]:starts[B + 1]], sorted by A) and C_connect [E]. Made once."""
        cached = self._in_edges.get(depth)
        if cached is None:
            M = self.n_segments
            src = np.concatenate([self.pred[:, :depth].ravel(), np.repeat(np.arange(M, dtype=np.int32), depth)])
            dst = np.concatenate([np.repeat(np.arange(M, dtype=np.int32), depth), self.succ[:, :depth].ravel()])
            cost = np.concatenate([self.pred_cost[:, :depth].ravel(), self.succ_cost[:, :depth].ravel()])
            _, first = np.unique(dst.astype(np.int64) * M + src, return_index=True)  # sorted by B, then A
            starts = np.searchsorted(dst[first], np.arange(M + 1))
            cached = self._in_edges[depth] = (src[first], starts, cost[first])
        return cached

    def row(self, a: int) -> np.ndarray:
        """C_connect [M] out of segment a into every segment (exact)."""
        return self.costs.block(slice(a, a + 1), slice(None))[0]

    def column(self, b: int) -> np.ndarray:
        """C_connect [M] into segment b from every segment (exact)."""
        return self.costs.block(slice(None), slice(b, b + 1))[:, 0]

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
            return TransitionGraph(*(arrays[n] for n in names), k, FeatureCosts(f), complete=deep == M - 1)
        log.warning("the cached transition graph %s is damaged; computing it again", key[:12])
    graph = build_graph(f, k, deep, progress, cancelled)
    cache.save_arrays("transitions", key, {n: getattr(graph, n) for n in names})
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
        self.src, self.starts, cost = graph.in_edges(depth)
        self.weight = (beta * cost).astype(np.float32)
        self.complete = depth >= M - 1
        floor_in = (beta * graph.pred_cost[:, depth - 1]).astype(np.float32)
        floor_out = (beta * graph.succ_cost[:, depth - 1]).astype(np.float32)
        self.floor_in = np.full(M, np.inf, np.float32) if self.complete else floor_in
        self.by_floor_out = np.argsort(floor_out, kind="stable")
        self.floor_out_sorted = floor_out[self.by_floor_out]
        # A with floor_out(A) <= floor_in(B) are bounded by floor_in(B), the others by their own floor
        self.split = np.searchsorted(self.floor_out_sorted, self.floor_in, side="right")
        self._buffer = np.empty(len(self.src), np.float32)

    def minimum(self, cost: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """The least cost[A] + w(A, B) over B's listed in-edges, for every B or for ``targets``."""
        if targets is None:
            vals = np.take(cost, self.src, out=self._buffer)
            vals += self.weight
            return np.minimum.reduceat(vals, self.starts[:-1])
        lengths = self.starts[targets + 1] - self.starts[targets]
        offsets = np.cumsum(lengths) - lengths
        edges = np.repeat(self.starts[targets] - offsets, lengths) + np.arange(lengths.sum())
        return np.minimum.reduceat(cost[self.src[edges]] + self.weight[edges], offsets)

    def bound(self, cost: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """A lower bound on cost[A] + w(A, B) over the joins into B that are not listed."""
        c = cost[self.by_floor_out]
        low = np.minimum.accumulate(c)  # min cost over A sorted below a split
        high = np.minimum.accumulate((c + self.floor_out_sorted)[::-1])[::-1]  # over A above it
        split, floor = (self.split, self.floor_in) if targets is None else (self.split[targets], self.floor_in[targets])
        below = np.where(split > 0, low[np.maximum(split - 1, 0)] + floor, np.inf)
        above = np.where(split < len(low), high[np.minimum(split, len(low) - 1)], np.inf)
        return np.minimum(below, above)

    def reaching(self, cost: np.ndarray, b: int, best: float) -> int | None:
        """A listed A with cost[A] + w(A, b) <= ``best``, or None."""
        edges = slice(self.starts[b], self.starts[b + 1])
        vals = cost[self.src[edges]] + self.weight[edges]
        i = int(np.argmin(vals))
        return int(self.src[edges][i]) if vals[i] <= best else None


@dataclass
class LayerRelaxer:
    """One exact step of the layered dynamic programme over a transition graph, for one beta.

    ``relax(cost)`` returns best [M] = min_A cost[A] + w(A, B), with w = beta
    C_connect in float32 (inf on A = B), exactly as the dense programme finds it;
    ``predecessor`` the minimising A of one B. A step runs in stages, each only
    for the segments the one before left unproved: the graph's first k joins of
    every segment and the bound over the rest; the deep lists and their bound;
    when many are still open, the exact rows of the CHEAPEST cheapest segments of
    the layer (the bound then covers the others only); the exact column. ``deep`` and ``fallbacks`` count the (layer, B) steps that
    needed the second and the third stage; ``layers`` and ``fallback_layers`` the
    steps and those with any exact column.
    """

    graph: TransitionGraph
    beta: float
    deep: int = 0
    fallbacks: int = 0
    layers: int = 0
    fallback_layers: int = 0

    def __post_init__(self) -> None:
        g = self.graph
        self.first = ListedJoins(g, g.k, self.beta)
        self.second = ListedJoins(g, g.pred.shape[1], self.beta)
        self.columns = ColumnCache(g, self.beta)
        self.rows = ColumnCache(g, self.beta, rows=True)
        self.cheapest = 0

    @property
    def n_edges(self) -> int:
        return len(self.first.src)

    def relax(self, cost: np.ndarray, needed: np.ndarray | None = None) -> np.ndarray:
        """best [M] = min_A cost[A] + w(A, B) for the layer costs ``cost`` [M]; with ``needed`` [M]
        bool, only those entries are exact (the others are the listed minimum, an upper bound: e.g.
        segments the next bar cannot use). ``predecessor`` recovers the minimising A of one B."""
        cost = np.asarray(cost, np.float32)
        best = self.first.minimum(cost)
        self.layers += 1
        if self.first.complete:
            return best
        unproved = best > self.first.bound(cost)
        open_ = np.flatnonzero(unproved if needed is None else unproved & needed)
        if not len(open_):
            return best
        self.deep += len(open_)
        best[open_] = np.minimum(best[open_], self.second.minimum(cost, open_))
        if self.second.complete:
            return best
        rest = cost
        unproved = best[open_] > self.second.bound(cost, open_)
        if unproved.sum() > CHEAPEST:
            # a few very cheap segments (e.g. those that join a pin well) leave many steps open:
            # their exact rows settle every join out of them, and the bound covers only the others
            cheap = np.argpartition(cost, CHEAPEST)[:CHEAPEST]
            self.cheapest += 1
            open_ = open_[unproved]
            best[open_] = np.minimum(best[open_], (cost[cheap, None] + self.rows.get(cheap)[:, open_]).min(axis=0))
            rest = cost.copy()
            rest[cheap] = np.inf
            unproved = best[open_] > self.second.bound(rest, open_)
        open_ = open_[unproved]
        if len(open_):
            self.fallbacks += len(open_)
            self.fallback_layers += 1
            self._exact(cost, open_, best)
        return best

    def predecessor(self, cost: np.ndarray, b: int, best: float) -> int:
        """The A with cost[A] + w(A, b) = ``best`` (the value ``relax`` gave b): from b's first
        listed joins when they reach it, else its deep ones, else its exact column."""
        for joins in (self.first, self.second):
            a = joins.reaching(cost, b, best)
            if a is not None:
                return a
        return int(np.argmin(cost + self.columns.get(np.array([b]))[0]))  # rows reach it, or the column

    def _exact(self, cost: np.ndarray, targets: np.ndarray, best: np.ndarray) -> None:
        """best at ``targets`` over every A, from their exact columns."""
        step = max(1, min(256, self.columns.capacity // 2))  # bounded temporaries
        for c0 in range(0, len(targets), step):
            chunk = targets[c0:c0 + step]
            best[chunk] = (cost[None, :] + self.columns.get(chunk)).min(axis=1)


class ColumnCache:
    """Exact columns w(., B) = beta C_connect(., B) (float32 [M], inf at B), or with ``rows`` the
    rows w(A, .), kept in a store of bounded size (oldest out first): the segments a layer step
    needs them for tend to recur layer after layer and solve after solve."""

    def __init__(self, graph: TransitionGraph, beta: float, max_bytes: int = COLUMN_CACHE_BYTES,
                 rows: bool = False) -> None:
        M = graph.n_segments
        self.graph, self.beta, self.rows = graph, beta, rows
        self.capacity = int(max(2, min(M, max_bytes // (4 * M))))
        self.store = np.empty((self.capacity, M), np.float32)  # pages are touched only as slots fill
        self.slot_of = np.full(M, -1, np.int64)
        self.owner = np.full(self.capacity, -1, np.int64)
        self.hand = 0
        self.computed = 0

    def get(self, cols: np.ndarray) -> np.ndarray:
        """[len(cols), M] the columns of ``cols`` (at most ``capacity`` of them)."""
        cols = np.asarray(cols, np.int64)
        missing = np.unique(cols[self.slot_of[cols] < 0])
        if len(missing):
            slots = (self.hand + np.arange(len(missing))) % self.capacity
            self.hand = int((self.hand + len(missing)) % self.capacity)
            evicted = self.owner[slots]
            self.slot_of[evicted[evicted >= 0]] = -1
            costs = self.graph.costs
            block = costs.block(missing, slice(None)) if self.rows else costs.block(slice(None), missing).T
            block = (self.beta * block).astype(np.float32)
            block[np.arange(len(missing)), missing] = np.inf
            self.store[slots] = block
            self.owner[slots] = missing
            self.slot_of[missing] = slots
            self.computed += len(missing)
        return self.store[self.slot_of[cols]]
