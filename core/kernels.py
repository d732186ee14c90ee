"""Compiled loops where a loop does better than numpy: the layer steps, and forward kinematics.

- ``lower_bound_row``: a lower-bound row, in one call, not a dozen array operations. It reads
  every segment's own list of cheapest joins in, which numpy reads whole ([M, depth] gathers),
  though a list sorted by join cost can stop at the first join that cannot lower what the row
  holds. The loop first reads every own-list join out of the row's cheapest sources (the lists
  grouped by source, ``TransitionGraph.own_by_source``), so that a list stops at the first join
  that even the dearest of the rest cannot lower: on real capture it reads about a twentieth
  of the lists (and pushes about as many joins), against a half stopping at the cheapest
  source's cost.
- ``least_per_group_rows``: a layer step's first stage (every segment's listed joins in, grouped
  by segment) read in one pass, not gathered into a temporary and reduced (a third faster).
- ``least_into_targets``: the same for the targets a step's later stage reads (a part of their
  own deep lists, and the joins into them that other segments list), without gathering the
  lists into temporaries first.
- ``unlisted_bound``: the bound on the joins no list holds, one pass each way over the sources
  sorted by their floors, not a dozen array operations of a few microseconds each.
- ``join_costs``: exact C_connect of pairs (a pinned segment's joins out and in, the joins a
  step computes exactly) in one pass, not through [n, L, 3] temporaries (nine times faster).
- ``pushed_row``: a bounded step from a few sources (most steps of the repetition search) in
  one call, not a dozen numpy calls of a few microseconds each.
- ``world_transforms``: forward kinematics frame by frame and joint by joint, not a dozen array
  operations per depth of the skeleton (ten times faster over a dance: the stitcher, the foot
  clean-up and the viewport's joint positions run it on every re-stitch).

numba (installed with librosa) compiles them once into its on-disk cache, but loading numba
takes about 0.6 s of a new process, more than a one-off ``choreo generate`` gains: so a
long-lived process asks for them (the studio once it is up, ``load_in_background``), and until
they are loaded the numpy code of ``core.transitions`` and ``core.motion.kinematics`` runs. Both give the same rows to the bit
(the exact joins to float32 rounding: their float64 sums run in another order).
"""
from __future__ import annotations

import logging
import threading
from typing import Callable

import numpy as np

log = logging.getLogger("choreo")
# the compiled loops, once loaded
_lower: Callable | None = None
_least_grouped: Callable | None = None
_least_into: Callable | None = None
_unlisted: Callable | None = None
_join_costs: Callable | None = None
_world: Callable | None = None
_pushed: Callable | None = None
_loading: threading.Thread | None = None


def _compile() -> tuple[Callable, ...]:
    import numba

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def least_sorted(cost, least_cost, src, weight, row, r0, r1):
        n = src.shape[1]
        for b in range(r0, r1):
            # four running minima, tested for the stop every eight joins: each minimum waits on the
            # one before, so a single one ran at half the speed (the few joins read past the stop
            # cannot lower the least)
            l0 = l1 = l2 = l3 = row[b]
            j = 0
            while j + 8 <= n:
                if weight[b, j] + least_cost >= min(min(l0, l1), min(l2, l3)):  # float32 as numpy adds
                    break
                l0 = min(l0, cost[src[b, j]] + weight[b, j])
                l1 = min(l1, cost[src[b, j + 1]] + weight[b, j + 1])
                l2 = min(l2, cost[src[b, j + 2]] + weight[b, j + 2])
                l3 = min(l3, cost[src[b, j + 3]] + weight[b, j + 3])
                l0 = min(l0, cost[src[b, j + 4]] + weight[b, j + 4])
                l1 = min(l1, cost[src[b, j + 5]] + weight[b, j + 5])
                l2 = min(l2, cost[src[b, j + 6]] + weight[b, j + 6])
                l3 = min(l3, cost[src[b, j + 7]] + weight[b, j + 7])
                j += 8
            low = min(min(l0, l1), min(l2, l3))
            while j < n and weight[b, j] + least_cost < low:  # no later join can lower it
                low = min(low, cost[src[b, j]] + weight[b, j])
                j += 1
            row[b] = low

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def least_from(cost, sources, starts, target, weight, row):
        for a in sources:
            c = cost[a]
            for e in range(starts[a], starts[a + 1]):  # stored whether lower or not: twice as fast as a branch
                row[target[e]] = min(row[target[e]], c + weight[e])

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def least_grouped(cost, src, weight, starts, row, g0, g1):
        n, G = len(src), len(starts)
        for g in range(g0, g1):
            low = np.float32(np.inf)
            for e in range(starts[g], starts[g + 1] if g + 1 < G else n):
                v = cost[src[e]] + weight[e]
                if v < low:
                    low = v
            row[g] = low

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def least_into(cost, src, weight, j0, j1, extra_src, extra_weight, extra_starts, targets, row, t0, t1):
        for t in range(t0, t1):
            b = targets[t]
            low = np.float32(np.inf)
            for j in range(j0, j1):
                v = cost[src[b, j]] + weight[b, j]
                if v < low:
                    low = v
            if len(extra_starts):
                for e in range(extra_starts[b], extra_starts[b + 1]):
                    v = cost[extra_src[e]] + extra_weight[e]
                    if v < low:
                        low = v
            row[t] = low

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def unlisted(cost, by_floor_out, floor_out_sorted, split, floor_in, targets, row):
        n = len(cost)
        low = np.empty(n, np.float32)  # min cost over A sorted below a split
        high = np.empty(n, np.float32)  # min cost + floor_out over A from a split on
        m = np.float32(np.inf)
        for i in range(n):
            m = min(m, cost[by_floor_out[i]])
            low[i] = m
        m = np.float32(np.inf)
        for i in range(n - 1, -1, -1):
            m = min(m, cost[by_floor_out[i]] + floor_out_sorted[i])
            high[i] = m
        for t in range(len(targets)):
            b = targets[t]
            s = split[b]
            below = low[s - 1] + floor_in[b] if s > 0 else np.float32(np.inf)
            row[t] = min(below, high[s]) if s < n else below

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def lower(cost, n_cheap, by_floor_out, floor_out_sorted, split, floor_in, out_starts, out_target, out_weight,
              src, weight, succ, succ_weight, succ_extra, extra_src, extra_weight, extra_starts, with_extras, row):
        unlisted(cost, by_floor_out, floor_out_sorted, split, floor_in, np.arange(len(row)), row)
        least = np.partition(cost, n_cheap)[n_cheap]
        least_from(cost, np.flatnonzero(cost < least), out_starts, out_target, out_weight, row)
        least_sorted(cost, least, src, weight, row, 0, len(row))
        # an extra join into b costs at least floor_in[b] (b's own list lacks it): only sources
        # under the largest row[b] - floor_in[b] can lower any entry (float64: the differences exact)
        reach = -np.inf
        for b in range(len(row)):
            reach = max(reach, np.float64(row[b]) - np.float64(floor_in[b]))
        n_sources = 0
        for a in range(len(cost)):
            n_sources += cost[a] < reach
        if n_sources * succ.shape[1] > len(extra_src):  # most would: by target
            for b in with_extras:
                for e in range(extra_starts[b], extra_starts[b + 1]):
                    row[b] = min(row[b], cost[extra_src[e]] + extra_weight[e])
            return -1
        pushed = 0
        for a in range(len(cost)):
            if cost[a] < reach:
                for j in range(succ.shape[1]):
                    if succ_extra[a, j]:
                        row[succ[a, j]] = min(row[succ[a, j]], cost[a] + succ_weight[a, j])
                        pushed += 1
        return pushed

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def join_costs(x, ra, e, rb, a, b, link_weights, still, eps, out, i0, i1):
        for i in range(i0, i1):
            p, q = a[i], b[i]
            total = 0.0
            for link in range(x.shape[1]):
                g0, g1, g2 = e[q, link, 0] - x[p, link, 0], e[q, link, 1] - x[p, link, 1], e[q, link, 2] - x[p, link, 2]
                s = x[p, link, 0] * e[q, link, 0] + x[p, link, 1] * e[q, link, 1] + x[p, link, 2] * e[q, link, 2]
                n2 = g0 * g0 + g1 * g1 + g2 * g2
                if n2 > still:  # h(0) = 0: the link term vanishes
                    out_going = max(g0 * ra[p, link, 0] + g1 * ra[p, link, 1] + g2 * ra[p, link, 2], 0.0)
                    in_coming = max(g0 * rb[q, link, 0] + g1 * rb[q, link, 1] + g2 * rb[q, link, 2], 0.0)
                    s += out_going * in_coming / n2
                total += s * link_weights[link]
            total = max(total, eps)
            out[i] = 1.0 / (total * total)

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def world(rotations, offsets, parents, quats, positions):
        for t in range(rotations.shape[0]):
            for j in range(rotations.shape[1]):
                x, y, z, w = rotations[t, j, 0], rotations[t, j, 1], rotations[t, j, 2], rotations[t, j, 3]
                n = np.sqrt(x * x + y * y + z * z + w * w)
                if n > 0:
                    x, y, z, w = x / n, y / n, z / n, w / n
                else:  # no rotation stored: the identity
                    x, y, z, w = 0.0, 0.0, 0.0, 1.0
                vx, vy, vz = offsets[t, j, 0], offsets[t, j, 1], offsets[t, j, 2]
                p = parents[j]
                if p < 0:
                    quats[t, j, 0], quats[t, j, 1], quats[t, j, 2], quats[t, j, 3] = x, y, z, w
                    positions[t, j, 0], positions[t, j, 1], positions[t, j, 2] = vx, vy, vz
                    continue
                # the products of core.motion.kinematics, term for term
                ax, ay, az, aw = quats[t, p, 0], quats[t, p, 1], quats[t, p, 2], quats[t, p, 3]
                quats[t, j, 0] = aw * x + ax * w + ay * z - az * y
                quats[t, j, 1] = aw * y - ax * z + ay * w + az * x
                quats[t, j, 2] = aw * z + ax * y - ay * x + az * w
                quats[t, j, 3] = aw * w - ax * x - ay * y - az * z
                tx, ty, tz = 2 * (ay * vz - az * vy), 2 * (az * vx - ax * vz), 2 * (ax * vy - ay * vx)
                positions[t, j, 0] = positions[t, p, 0] + (vx + aw * tx + ay * tz - az * ty)
                positions[t, j, 1] = positions[t, p, 1] + (vy + aw * ty + az * tx - ax * tz)
                positions[t, j, 2] = positions[t, p, 2] + (vz + aw * tz + ax * ty - ay * tx)

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def pushed(cost, sources, succ, succ_weight, within, needed, complete):
        M, D = len(cost), succ.shape[1]
        best = np.full(M, np.inf, np.float32)
        floor = np.float32(np.inf)
        for a in sources:
            c = cost[a]
            for j in range(D):
                v = succ_weight[a, j] + c
                if v < best[succ[a, j]]:
                    best[succ[a, j]] = v
            if D and not complete and succ_weight[a, D - 1] + c < floor:
                floor = succ_weight[a, D - 1] + c
        if floor > within.max():  # only the listed joins' targets can be under their limits
            for a in sources:
                for j in range(D):
                    b = succ[a, j]
                    if best[b] > within[b] or (len(needed) and not needed[b]):
                        best[b] = np.inf
            return best, np.empty(0, np.intp)
        open_ = np.zeros(M, np.bool_)
        for b in range(M):
            if min(best[b], floor) <= within[b] and (not len(needed) or needed[b]):
                open_[b] = best[b] > floor
            else:
                best[b] = np.inf
        return best, np.flatnonzero(open_)

    probe = np.zeros(1, np.float32)
    least_grouped(probe, np.zeros(1, np.intp), probe, np.zeros(1, np.intp), probe.copy(), 0, 1)
    unlisted(probe, np.zeros(1, np.intp), probe, np.zeros(1, np.intp), probe, np.zeros(0, np.intp), probe.copy())
    one, none = np.zeros(1, np.intp), np.zeros(2, np.intp)
    lower(probe, 0, one, probe, one, probe, none, np.zeros(1, np.int32), probe, one.reshape(1, 1), probe.reshape(1, 1),
          np.zeros((1, 1), np.int32), probe.reshape(1, 1), np.zeros((1, 1), np.bool_), one, probe, none, one, probe.copy())
    world(np.zeros((1, 1, 4)), np.zeros((1, 1, 3)), -np.ones(1, np.intp), np.empty((1, 1, 4)), np.empty((1, 1, 3)))
    unit = np.zeros((1, 1, 3))
    join_costs(unit, unit, unit, unit, np.zeros(1, np.intp), np.zeros(1, np.intp), np.ones(1), 0.0, 1.0, probe.copy(),
               0, 1)
    for starts in (np.zeros(0, np.intp), np.zeros(2, np.intp)):
        least_into(probe, np.zeros((1, 1), np.intp), probe.reshape(1, 1), 0, 1, np.zeros(0, np.intp), probe[:0],
                   starts, np.zeros(1, np.intp), probe.copy(), 0, 1)
    for needed in (np.zeros(0, np.bool_), np.ones(1, np.bool_)):
        pushed(probe, np.zeros(1, np.intp), np.zeros((1, 1), np.int32), probe.reshape(1, 1), probe, needed, False)
    return lower, least_grouped, least_into, unlisted, join_costs, world, pushed


def _load() -> None:
    global _lower, _least_grouped, _least_into, _unlisted, _join_costs, _world, _pushed
    try:
        _lower, _least_grouped, _least_into, _unlisted, _join_costs, _world, _pushed = _compile()
    except Exception as error:  # numba missing or broken: the numpy code runs
        log.info("the compiled loops are not available (%s); the numpy code runs instead", error)


def load_in_background() -> None:
    """Start loading the compiled loops on a thread, once per process (a later call does nothing).
    The thread is not a daemon: a process ending meanwhile waits for it rather than stopping numba
    halfway through writing its cache."""
    global _loading
    if _loading is None:
        _loading = threading.Thread(target=_load, name="choreo-compile-loops")
        _loading.start()


def wait_until_loaded() -> bool:
    """Load the compiled loops now if no thread is at it, wait for them; whether they loaded."""
    load_in_background()
    _loading.join()
    return _lower is not None


def loaded() -> bool:
    """Whether the compiled loops are loaded (so far: a loading thread may still be at it)."""
    return _lower is not None


def lower_bound_row(cost: np.ndarray, n_cheap: int, floors: tuple, by_source: tuple, own: tuple, succ: tuple,
                    extras: tuple) -> tuple[np.ndarray, int] | None:
    """[M] min over the listed joins into each b (its own list and the extra joins into it) of
    cost[a] + w and the bound on the joins no list holds, as ``core.transitions.DeepJoins.lower``
    reads it (to the bit), in one call; and how many extra joins it read from their sources (-1:
    every extra join, by target). None until the compiled loop is loaded.

    The own lists are read from the bound and from every own-list join of the ``n_cheap``
    cheapest sources, each only as far as a join from a dearer source could lower its entry;
    the extra joins from the sources that can lower some entry.

    cost [M] float32; floors (by_floor_out, floor_out_sorted, split, floor_in) as
    ``unlisted_bound`` reads them; by_source the own lists' joins grouped by source (starts [M + 1]
    intp: a's from starts[a] to starts[a + 1], target [E] int32, weight [E] float32);
    own (src [M, n] intp, weight [M, n] float32, rows ascending); succ (succ [M, D] int32, weight
    [M, D] float32, extra [M, D] bool: the successor joins that are extra); extras (src [E] intp,
    weight [E] float32, starts [M + 1] intp, with [W] intp: the b with any), grouped by target.
    """
    loop = _lower
    if loop is None:
        return None
    row = np.empty(len(cost), np.float32)
    pushed = loop(cost, n_cheap, *floors, *by_source, *own, *succ, *extras, row)
    return row, pushed


def least_per_group_rows(cost: np.ndarray, src: np.ndarray, weight: np.ndarray, starts: np.ndarray,
                         row: np.ndarray, g0: int, g1: int) -> bool:
    """row[g] = min over the joins e of group g of cost[src[e]] + weight[e], for the groups g in
    [g0, g1), in place: groups are consecutive runs of src from ``starts`` [G] (the last to the
    end of src), none empty; False, the row untouched, until the compiled loop is loaded.

    cost [M] float32, src [n] intp, weight [n] float32, starts [G] intp, row [G] float32.
    """
    loop = _least_grouped
    if loop is None:
        return False
    loop(cost, src, weight, starts, row, g0, g1)
    return True


def least_into_targets(cost: np.ndarray, src: np.ndarray, weight: np.ndarray, places: tuple[int, int],
                       extras: tuple[np.ndarray, np.ndarray, np.ndarray] | None, targets: np.ndarray,
                       row: np.ndarray, t0: int, t1: int) -> bool:
    """row[t] = min over j in ``places`` of cost[src[b, j]] + weight[b, j] and over the ``extras``
    joins into b, for b = targets[t] and t in [t0, t1), in place; False, the row untouched, until
    the compiled loop is loaded.

    cost [M] float32, src [M, n] intp, weight [M, n] float32, places (j0, j1), extras (src [E]
    intp, weight [E] float32, starts [M + 1] intp: b's joins from starts[b] to starts[b + 1]) or
    None, targets [T] intp, row [T] float32.
    """
    loop = _least_into
    if loop is None:
        return False
    extra_src, extra_weight, extra_starts = extras or (_NO_JOINS, np.zeros(0, np.float32), _NO_JOINS)
    loop(cost, src, weight, places[0], places[1], extra_src, extra_weight, extra_starts, targets, row, t0, t1)
    return True


def unlisted_bound(cost: np.ndarray, by_floor_out: np.ndarray, floor_out_sorted: np.ndarray, split: np.ndarray,
                   floor_in: np.ndarray, targets: np.ndarray | None) -> np.ndarray | None:
    """[T] min over A of cost[A] + max(floor_in[b], floor_out[A]) for each b of ``targets`` (every
    b when None), as ``ListedJoins.bound`` reads it from A sorted by floor_out (``split[b]``: how
    many of them have floor_out <= floor_in[b]); None until the compiled loop is loaded.

    cost [M] float32, by_floor_out [M] intp, floor_out_sorted [M] float32, split [M] intp,
    floor_in [M] float32, targets [T] intp.
    """
    loop = _unlisted
    if loop is None:
        return None
    targets = np.arange(len(split)) if targets is None else np.asarray(targets, np.intp)
    row = np.empty(len(targets), np.float32)
    loop(cost, by_floor_out, floor_out_sorted, split, floor_in, targets, row)
    return row


def join_costs(units: list[np.ndarray], a: np.ndarray, b: np.ndarray, link_weights: np.ndarray, still: float,
               eps: float, out: np.ndarray, i0: int, i1: int) -> bool:
    """out[i] = C_connect of the pair (a[i], b[i]) for i in [i0, i1), in place, as
    ``core.connect.connect_cost_units`` computes it (float64, each sum in its own order, so equal
    to it to float32 rounding); False, ``out`` untouched, until the compiled loop is loaded.

    units : the unit join directions exit_dir, exit_rate, entry_dir, entry_rate, each [M, L, 3]
        float64; a, b [n] intp; link_weights [L] float64; out [n] float32.
    """
    loop = _join_costs
    if loop is None:
        return False
    loop(*units, a, b, link_weights, still, eps, out, i0, i1)
    return True


def world_transforms(rotations: np.ndarray, offsets: np.ndarray, parents: np.ndarray):
    """World quaternions [T, J, 4] and positions [T, J, 3] of every joint, as
    ``core.motion.kinematics.forward_kinematics`` computes them (the same products in the same
    order, so to the bit), or None until the compiled loop is loaded.

    rotations [T, J, 4] float64 local quaternions (x, y, z, w), offsets [T, J, 3] float64,
    parents [J] intp, every parent before its children (-1: a root).
    """
    loop = _world
    if loop is None:
        return None
    T, J = rotations.shape[:2]
    quats, positions = np.empty((T, J, 4)), np.empty((T, J, 3))
    loop(rotations, offsets, parents, quats, positions)
    return quats, positions


_NO_JOINS = np.zeros(0, np.intp)
_NOT_NEEDED = np.zeros(0, np.bool_)  # "every target needed", in the loop's types


def pushed_row(cost: np.ndarray, sources: np.ndarray, succ: np.ndarray, succ_weight: np.ndarray,
               within: np.ndarray, needed: np.ndarray | None, complete: bool):
    """The first stage of a bounded layer step read forward from its few finite sources, as
    ``LayerRelaxer._pushed`` computes it: (row [M], the targets left open), or None until the
    compiled loop is loaded.

    cost, within [M] float32, sources [S] intp, succ [M, D] int32 and succ_weight [M, D] float32
    (each segment's successor list), needed [M] bool or None, complete: whether the lists hold
    every join.
    """
    loop = _pushed
    if loop is None:
        return None
    return loop(cost, sources, succ, succ_weight, within, _NOT_NEEDED if needed is None else needed, complete)
