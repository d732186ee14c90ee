"""Music-similarity retrieval (after Lee, Lee & Park 2012): a dance made for similar music suits this music.

The library's own music is analysed; the motion is never compared with the music.

1. Features: the 30-D frame vectors of ``core.music.features``, normalised to
   zero mean and unit variance over all of the library's music; a unit's
   vector is the mean over its frames.
2. Units: novelty segments (``core.music.novelty``) of each library dance's
   music and of the song, or bars (``unit="bar"``); with ``snap_to_bars`` the
   novelty boundaries move to the nearest bar line, so units are whole bars.
3. Clustering: k-means (scikit-learn) of the library's unit vectors, about
   ``per_cluster`` units per cluster. A song unit's candidates are the members
   of the cluster with the nearest centre.
4. Synchronisation: each candidate is played at the song's tempo (the ratio of
   the two tempi, folded by octaves into [0.75, 1.5)) and shifted by the lag
   that maximises the cross-correlation of its novelty curve with the song
   unit's, among the lags that put a source bar line (beat, without snapping)
   on the song unit's first one; a candidate shorter than the song unit is
   repeated, and the part that matches is cut out.
5. Automatic choice: among each song unit's candidates, the sequence with the
   least sum of C_connect at the joins plus ``music_weight`` times the music
   distance, exactly (dynamic programming over the units, pins included).
   Joins are the engine's cubic inertialisation, not the paper's 4 % splines.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..connect import connect_cost_matrix
from ..fill import fits_stretch, layered_shortest_path
from ..library import Library
from ..music.features import frame_rate, normaliser, song_frame_features, span_means
from ..music.novelty import DELTA, KERNEL, LAMBDA, MIN_GAP, WINDOW, best_lag, novelty, snap_to_grid
from ..plan import Pin, Placement, Plan
from .base import Method, MethodError, Parameter, Request, pin_placement

MIN_TEMPO_RATIO, MAX_TEMPO_RATIO = 0.75, 1.5


@dataclass
class Units:
    """The library's units for one unit kind: source spans, their music vectors and clusters.

    dance [U] dance index; span [U, 2] motion seconds; segment [U] library segment index or -1;
    vector [U, 30]; label [U] cluster; centres [C, 30].
    """

    dance: np.ndarray
    span: np.ndarray
    segment: np.ndarray
    vector: np.ndarray
    label: np.ndarray
    centres: np.ndarray

    def nearest_clusters(self, vectors: np.ndarray) -> np.ndarray:
        """[S, C] cluster indices of each vector [S, 30], nearest centre first."""
        d2 = ((vectors[:, None, :] - self.centres[None]) ** 2).sum(-1)
        return np.argsort(d2, axis=1, kind="stable")


@dataclass
class Model:
    """What the method derives from a library: normalisation, each dance's novelty, the units."""

    mean: np.ndarray
    std: np.ndarray
    curves: dict[int, np.ndarray]  # dance -> novelty curve of its music (audio frames)
    units: dict[str, Units]


def fold_tempo_ratio(ratio: float) -> float:
    """``ratio`` times a power of two, in [0.75, 1.5): tempo octaves are the same dance speed."""
    while ratio >= MAX_TEMPO_RATIO:
        ratio /= 2
    while ratio < MIN_TEMPO_RATIO:
        ratio *= 2
    return ratio


class Similarity(Method):
    name = "similarity"
    title = "Music similarity"
    summary = ("Dances whose own music resembles the song's: novelty segments, k-means clusters of the "
               "library's music, cross-correlation alignment, best connections.")
    PARAMETERS = (
        Parameter("unit", "novelty", "segment unit for the library and the song", choices=("novelty", "bar")),
        Parameter("snap_to_bars", True, "move novelty boundaries to the nearest bar line"),
        Parameter("per_cluster", 10, "about this many library units per k-means cluster", low=1),
        Parameter("kernel", KERNEL, "novelty kernel width, frames of 62.5 ms", low=4),
        Parameter("delta", DELTA, "novelty threshold: absolute part", low=0.0),
        Parameter("lam", LAMBDA, "novelty threshold: weight of the local median", low=0.0),
        Parameter("window", WINDOW, "novelty threshold: frames of the local median", low=1),
        Parameter("min_gap", MIN_GAP, "seconds between novelty boundaries", low=0.1),
        Parameter("music_weight", 0.2, "weight of the music distance against C_connect", low=0.0),
        Parameter("seed", 0, "k-means initialisation", low=0),
    )

    def __init__(self, **params) -> None:
        super().__init__(**params)
        self._models: dict[tuple, Model] = {}

    # -- the library side ----------------------------------------------------------------------
    def _novelty(self, frames: np.ndarray):
        p = self.params
        return novelty(frames, frame_rate(), p["kernel"], p["delta"], p["lam"], p["window"], p["min_gap"])

    def model(self, lib: Library, allowed: np.ndarray | None) -> Model:
        key = (id(lib), None if allowed is None else np.asarray(allowed, bool).tobytes())
        if key not in self._models:
            self._models = {key: self._build_model(lib, allowed)}
        return self._models[key]

    def _build_model(self, lib: Library, allowed: np.ndarray | None) -> Model:
        with_music = [i for i, d in enumerate(lib.dances) if d.music_frames is not None and len(d.music_frames)]
        if not with_music:
            raise MethodError("method similarity compares the song with the library's own music, "
                              "and no dance of this library has music")
        mean, std = normaliser(np.concatenate([lib.dances[i].music_frames for i in with_music]))
        seg_dance = np.array([s.dance for s in lib.segments])
        ok_segment = np.ones(len(lib), bool) if allowed is None else np.asarray(allowed, bool)
        ok_dance = {i for i in with_music if ok_segment[seg_dance == i].any()}
        if not ok_dance:
            raise MethodError("method similarity: no dance with music passes the tag filter")
        rate = frame_rate()
        curves, spans = {}, {"bar": [], "novelty": []}
        for i in sorted(ok_dance):
            d = lib.dances[i]
            z = (d.music_frames - mean) / std
            nov = self._novelty(z)
            curves[i] = nov.curve
            duration = d.motion.duration
            bounds = nov.boundaries - d.music_offset
            if self.params["snap_to_bars"]:
                bounds = snap_to_grid(bounds, d.grid.downbeats)
            grid_start = float(d.grid.bars[0, 0]) if self.params["snap_to_bars"] else 0.0
            grid_end = float(d.grid.bars[-1, 1]) if self.params["snap_to_bars"] else duration
            edges = np.unique(np.concatenate([[max(0.0, grid_start)], bounds, [min(duration, grid_end)]]))
            edges = edges[(edges >= max(0.0, grid_start)) & (edges <= min(duration, grid_end))]
            for a, b in zip(edges[:-1], edges[1:]):
                if b - a >= 0.5 * self.params["min_gap"]:
                    spans["novelty"].append((i, a, b, -1))
            for m in np.flatnonzero((seg_dance == i) & ok_segment):
                spans["bar"].append((i, *lib.segment_span(int(m)), int(m)))
        units = {}
        for kind, rows in spans.items():
            if not rows:
                continue
            dance = np.array([r[0] for r in rows])
            span = np.array([[r[1], r[2]] for r in rows])
            vector = np.zeros((len(rows), mean.shape[0]))
            for i in np.unique(dance):
                sel = dance == i
                d = lib.dances[i]
                vector[sel] = span_means((d.music_frames - mean) / std, rate, span[sel] + d.music_offset)
            label, centres = _kmeans(vector, self.params["per_cluster"], self.params["seed"])
            units[kind] = Units(dance, span, np.array([r[3] for r in rows]), vector, label, centres)
        return Model(mean, std, curves, units)

    # -- the song side -------------------------------------------------------------------------
    def _song(self, request: Request, model: Model):
        frames = (song_frame_features(request.song.path) - model.mean) / model.std
        return frames, self._novelty(frames)

    def song_units(self, request: Request, gap: tuple[float, float], song_novelty) -> np.ndarray:
        """[S, 2] song units inside a free span (s), cut at its ends (the pins)."""
        a, b = gap
        bars = request.bars
        inner_bars = bars[(bars[:, 0] >= a - 1e-6) & (bars[:, 1] <= b + 1e-6)]
        if self.params["unit"] == "bar" and len(inner_bars):
            return inner_bars
        bounds = song_novelty.boundaries
        if self.params["snap_to_bars"]:
            bounds = snap_to_grid(bounds, bars[:, 0])
        edges = np.concatenate([[a], bounds[(bounds > a + 1e-6) & (bounds < b - 1e-6)], [b]])
        # a piece shorter than half the minimum gap joins the piece before it
        keep = [0]
        for k in range(1, len(edges) - 1):
            if edges[k] - edges[keep[-1]] >= 0.5 * self.params["min_gap"]:
                keep.append(k)
        if b - edges[keep[-1]] < 0.5 * self.params["min_gap"] and len(keep) > 1:
            keep.pop()
        edges = np.append(edges[keep], b)
        return np.stack([edges[:-1], edges[1:]], axis=1)

    # -- candidates and their alignment ----------------------------------------------------------
    def _candidates(self, units: Units, vector: np.ndarray, usable: np.ndarray, least: int = 1) -> np.ndarray:
        """Unit indices of the nearest cluster(s) to ``vector``, ``usable`` ones, at least ``least``."""
        out = []
        for c in units.nearest_clusters(vector[None])[0]:
            out += list(np.flatnonzero((units.label == c) & usable))
            if len(out) >= least:
                break
        return np.array(out, int)

    def align(self, request: Request, model: Model, units: Units, u: int, start: float, end: float,
              song_curve: np.ndarray) -> list[tuple]:
        """Unit u of the library aligned to the song span [start, end): pieces (target start, target
        end, source start, source end, warp), more than one where the unit is repeated."""
        a, b = units.span[u]
        if self.params["unit"] == "bar":
            return [(start, end, a, b, {"kind": "uniform"})]
        d = request.library.dances[int(units.dance[u])]
        curve = model.curves[int(units.dance[u])]
        rate = frame_rate()
        n = max(1, int(round((end - start) * rate)))
        ref = song_curve[int(start * rate):int(start * rate) + n]
        ref = np.pad(ref, (0, n - len(ref)))
        song_bars = request.bars[(request.bars[:, 0] >= start - 1e-6) & (request.bars[:, 1] <= end + 1e-6)]
        source_bars = d.grid.bars[(d.grid.bars[:, 0] >= a - 1e-6) & (d.grid.bars[:, 1] <= b + 1e-6)]
        if self.params["snap_to_bars"] and len(song_bars) and len(source_bars):
            return _align_bars(song_bars, source_bars, ref, curve, d.music_offset, start, rate)
        return _align_tempo(request, d, a, b, start, end, ref, curve, rate)

    # -- the method ------------------------------------------------------------------------------
    def generate(self, request: Request) -> Plan:
        lib = request.library
        model = self.model(lib, request.allowed)
        kind = self.params["unit"]
        units = model.units[kind]
        frames, song_nov = self._song(request, model)
        rate = frame_rate()
        usable = self._usable(request, units)
        placements: list[Placement] = []
        total = 0.0
        pins = sorted(request.pins, key=lambda p: p.start)
        gaps = request.gaps()
        gap_at = {round(g[0], 6): g for g in gaps}
        t = float(request.bars[0, 0])
        pin_i = 0
        while t < request.bars[-1, 1] - 1e-6:
            if pin_i < len(pins) and abs(pins[pin_i].start - t) < 1e-6:
                placements.append(pin_placement(request, pins[pin_i]))
                t = pins[pin_i].end
                pin_i += 1
                continue
            a, b, before, after = gap_at[round(t, 6)]
            pieces, cost = self._fill_gap(request, model, units, usable, frames, song_nov, rate, (a, b), before, after)
            placements += pieces
            total += cost
            t = b
        return self.plan(placements, total, bar_based=kind == "bar")

    def _usable(self, request: Request, units: Units) -> np.ndarray:
        if self.params["unit"] != "bar":
            return np.ones(len(units.dance), bool)
        factor = np.median(request.bars[:, 1] - request.bars[:, 0]) / (units.span[:, 1] - units.span[:, 0])
        return fits_stretch(factor)

    def _fill_gap(self, request, model, units, usable, frames, song_nov, rate, gap, before: Pin | None,
                  after: Pin | None) -> tuple[list[Placement], float]:
        lib = request.library
        spans = self.song_units(request, gap, song_nov)
        vectors = span_means(frames, rate, spans)
        layers, nodes, entries, exits = [], [], [], []
        for (s, e), v in zip(spans, vectors):
            ok = usable.copy()
            if self.params["unit"] == "bar":
                ok &= fits_stretch((e - s) / (units.span[:, 1] - units.span[:, 0]))
            cands = self._candidates(units, v, ok if ok.any() else usable)
            aligned = [self.align(request, model, units, int(u), s, e, song_nov.curve) for u in cands]
            dist = np.sqrt(((units.vector[cands] - v) ** 2).mean(axis=1))
            entry_t = np.array([al[0][2] for al in aligned])
            exit_t = np.array([al[-1][3] - 1.0 / lib.fps for al in aligned])
            layers.append((cands, aligned, dist))
            nodes.append(self.params["music_weight"] * dist)
            entries.append(lib.pose_features(units.dance[cands], entry_t, "entry"))
            exits.append(lib.pose_features(units.dance[cands], exit_t, "exit"))
        edges = [connect_cost_matrix(*exits[k], *entries[k + 1]).astype(float) for k in range(len(layers) - 1)]
        f = lib.features
        if before is not None:
            m = lib.index(before.segment)
            nodes[0] = nodes[0] + connect_cost_matrix(f.exit_dir[m:m + 1], f.exit_rate[m:m + 1], *entries[0])[0]
        if after is not None:
            m = lib.index(after.segment)
            nodes[-1] = nodes[-1] + connect_cost_matrix(*exits[-1], f.entry_dir[m:m + 1], f.entry_rate[m:m + 1])[:, 0]
        path, cost = layered_shortest_path(nodes, edges)
        out = []
        for k, ((cands, aligned, dist), j) in enumerate(zip(layers, path)):
            connect = float(nodes[k][j] - self.params["music_weight"] * dist[j]) if k == 0 else float(edges[k - 1][path[k - 1], j])
            d = lib.dances[int(units.dance[cands[j]])]
            segment = int(units.segment[cands[j]])
            for t0, t1, s0, s1, warp in aligned[j]:
                out.append(Placement(float(t0), float(t1), d.name, d.mirrored, float(s0), float(s1), warp,
                                     segment=lib.segments[segment].id if segment >= 0 else None,
                                     cost={"connect": connect, "music": float(dist[j]),
                                           "cluster": float(units.label[cands[j]])}))
        return out, cost

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        lib = request.library
        model = self.model(lib, request.allowed)
        units = model.units[self.params["unit"]]
        frames, song_nov = self._song(request, model)
        v = span_means(frames, frame_rate(), np.array([[start, end]]))[0]
        cands = self._candidates(units, v, self._usable(request, units))
        aligned = [self.align(request, model, units, int(u), start, end, song_nov.curve)[0] for u in cands]
        dist = np.sqrt(((units.vector[cands] - v) ** 2).mean(axis=1))
        cost = self.params["music_weight"] * dist
        if previous is not None:
            d = lib.dance_index(previous.dance, previous.mirrored)
            exit_pose = lib.pose_features([d], [previous.source_end - 1.0 / lib.fps], "exit")
            entry = lib.pose_features(units.dance[cands], np.array([al[2] for al in aligned]), "entry")
            cost = cost + connect_cost_matrix(*exit_pose, *entry)[0]
        j = int(np.argmin(cost))
        d = lib.dances[int(units.dance[cands[j]])]
        t0, t1, s0, s1, _ = aligned[j]
        segment = int(units.segment[cands[j]])
        # live: the first piece of the alignment, played at its own rate over the whole span
        return Placement(start, end, d.name, d.mirrored, s0, s0 + (s1 - s0) * (end - start) / (t1 - t0),
                         segment=lib.segments[segment].id if segment >= 0 else None,
                         cost={"music": float(dist[j]), "cluster": float(units.label[cands[j]])})

    def candidates(self, request: Request, bar: int) -> tuple[np.ndarray, np.ndarray]:
        """The members of the bar's nearest music cluster (bar units), ranked by music distance."""
        lib = request.library
        model = self.model(lib, request.allowed)
        units = model.units["bar"]
        frames, _ = self._song(request, model)
        v = span_means(frames, frame_rate(), request.bars[bar:bar + 1])[0]
        rel_base, fits = super().candidates(request, bar)
        usable = fits[np.maximum(units.segment, 0)]
        members = self._candidates(units, v, usable, least=8)
        dist = np.sqrt(((units.vector - v) ** 2).mean(axis=1))
        rel = np.zeros(len(lib))
        rel[units.segment] = 1.0 / (1.0 + dist)
        allowed = np.zeros(len(lib), bool)
        allowed[units.segment[members]] = True
        return rel, allowed & fits


def _align_bars(song_bars: np.ndarray, source_bars: np.ndarray, ref: np.ndarray, curve: np.ndarray,
                offset: float, start: float, rate: float) -> list[tuple]:
    """Song bar r danced by source bar (k + r) mod n, k the bar lag whose warped novelty curve
    correlates best with the song's ``ref`` (frames from ``start``); bar lines map onto bar lines."""
    m, n = len(song_bars), len(source_bars)
    t = start + np.arange(len(ref)) / rate
    r = np.clip(np.searchsorted(song_bars[:, 0], t, side="right") - 1, 0, m - 1)
    u = np.clip((t - song_bars[r, 0]) / (song_bars[r, 1] - song_bars[r, 0]), 0, 1)
    centred = ref - ref.mean()
    scores = []
    for k in range(n):
        src = source_bars[(k + r) % n]
        times = src[:, 0] + u * (src[:, 1] - src[:, 0]) + offset
        scores.append(np.interp(times * rate, np.arange(len(curve)), curve) @ centred)
    k = int(np.argmax(scores))
    pieces, r0 = [], 0
    for r1 in range(1, m + 1):
        if r1 == m or (k + r1) % n == 0:
            idx = (k + np.arange(r0, r1)) % n
            target = list(song_bars[r0:r1, 0]) + [song_bars[r1 - 1, 1]]
            source = list(source_bars[idx, 0]) + [source_bars[idx[-1], 1]]
            warp = {"kind": "beats", "target": [float(x) for x in target], "source": [float(x) for x in source]} \
                if r1 - r0 > 1 else {"kind": "uniform"}
            pieces.append((target[0], target[-1], source[0], source[-1], warp))
            r0 = r1
    return pieces


def _align_tempo(request: Request, d, a: float, b: float, start: float, end: float, ref: np.ndarray,
                 curve: np.ndarray, rate: float) -> list[tuple]:
    """Source span [a, b) at the song's tempo, shifted by the novelty cross-correlation lag among
    lags that put a source beat on the span's first song beat; repeated when too short."""
    ratio = fold_tempo_ratio(request.song.grid.tempo / max(d.grid.tempo, 1e-6))
    need, unit_len = (end - start) * ratio, b - a
    beats = request.song.grid.beats
    first = beats[(beats >= start - 1e-6) & (beats < end)]
    lead = (first[0] - start) * ratio if len(first) else 0.0
    offsets = np.mod(d.grid.beats[(d.grid.beats >= a - 1e-6) & (d.grid.beats < b)] - a - lead, unit_len)
    if len(offsets) == 0:
        offsets = np.array([0.0])
    inside = offsets[offsets + need <= unit_len + 1e-6]
    choices = inside if len(inside) else offsets
    steps = np.arange(len(ref) + int(np.ceil(unit_len / ratio * rate)) + 1) * ratio / rate
    cand = np.interp((a + np.mod(steps, unit_len) + d.music_offset) * rate, np.arange(len(curve)), curve)
    lags = np.round(choices / ratio * rate).astype(int)
    lag = best_lag(ref, cand, lags)
    s = a + choices[int(np.argmin(np.abs(lags - lag)))]
    pieces, t = [], start
    while t < end - 1e-9:
        take = min((b - s) / ratio, end - t)
        if take > 1e-9:
            pieces.append([t, t + take, s, s + take * ratio, {"kind": "uniform"}])
            t += take
        s = a
    if len(pieces) > 1 and pieces[-1][1] - pieces[-1][0] < 0.25:
        # a sliver of a repeat is not worth a seam: the piece before it stretches over it
        sliver = pieces.pop()
        pieces[-1][1] = sliver[1]
    return [tuple(p) for p in pieces]


def _kmeans(vectors: np.ndarray, per_cluster: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(labels [U], centres [C, D]) of k-means with C = round(U / per_cluster) clusters (at least 1)."""
    from sklearn.cluster import KMeans
    # mirrored copies share their music: count distinct vectors, or k-means finds empty clusters
    distinct = len(np.unique(np.round(vectors, 6), axis=0))
    k = int(np.clip(round(distinct / per_cluster), 1, distinct))
    if k == 1:
        return np.zeros(len(vectors), int), vectors.mean(axis=0, keepdims=True)
    km = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(vectors)
    return km.labels_.astype(int), km.cluster_centers_
