"""Compiled loops for layer-step rows where a loop can stop reading and numpy cannot.

A lower-bound row reads every segment's own list of cheapest joins in: [M, depth] gathers,
though a list sorted by join cost can stop at the first join that, even from the cheapest
source, cannot lower what the row holds (about half of them on real capture, so a row takes
half the time; on libraries whose costs spread widely, nearly all, and it gains a fifth).
numba (installed with librosa) compiles that loop once into its on-disk cache, but loading
numba takes about 0.6 s of a new process, more than a one-off ``choreo generate`` gains: so
a long-lived process asks for it (the studio at launch, ``load_in_background``), and until it
is loaded rows are read whole by numpy. Both give the same row to the bit: the loop skips
only joins that cannot win.
"""
from __future__ import annotations

import logging
import threading
from typing import Callable

import numpy as np

log = logging.getLogger("choreo")
_least_sorted: Callable | None = None  # the compiled loop, once loaded
_loading: threading.Thread | None = None


def _compile() -> Callable:
    import numba

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def least_sorted(cost, least_cost, src, weight, row, r0, r1):
        for b in range(r0, r1):
            low = row[b]
            for j in range(src.shape[1]):
                w = weight[b, j]
                if w + least_cost >= low:  # float32 as numpy adds: no later join can lower it
                    break
                v = cost[src[b, j]] + w
                if v < low:
                    low = v
            row[b] = low

    probe = np.zeros(1, np.float32)
    least_sorted(probe, np.float32(0), np.zeros((1, 1), np.intp), probe.reshape(1, 1), probe.copy(), 0, 1)
    return least_sorted


def _load() -> None:
    global _least_sorted
    try:
        _least_sorted = _compile()
    except Exception as error:  # numba missing or broken: numpy reads every row whole
        log.info("the compiled layer-step loops are not available (%s); numpy reads the rows", error)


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
    return _least_sorted is not None


def least_per_sorted_row(cost: np.ndarray, least_cost: np.float32, src: np.ndarray, weight: np.ndarray,
                         row: np.ndarray, r0: int, r1: int) -> bool:
    """row[b] = min(row[b], min over j of cost[src[b, j]] + weight[b, j]) for the rows b in [r0, r1),
    in place, each row of ``weight`` ascending and ``least_cost`` = min(cost); False, the row
    untouched, until the compiled loop is loaded.

    cost [M] float32, src [G, n] intp, weight [G, n] float32, row [G] float32, all C-contiguous.
    """
    loop = _least_sorted
    if loop is None:
        return False
    loop(cost, least_cost, src, weight, row, r0, r1)
    return True
