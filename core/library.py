"""A motion library: dances of one hierarchy, cut into one segment per musical bar.

Folder format: ``NAME.bvh`` with, optionally, its own music ``NAME.wav|flac|ogg|mp3``
(audio time 0 = motion frame 0, shifted by ``audio_offset``) and ``NAME.json``
(``beats_per_bar``, ``first_downbeat`` seconds, ``bpm``, ``audio_offset`` seconds,
``tags``; all optional).

Every dance is played on one reference skeleton: the first dance's (by file
name). Other dances keep their joint rotations; their root path is scaled by the
ratio of skeleton scales, their bone offsets replaced by the reference's.
"""
from __future__ import annotations

import json
import logging
import os
import threading
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from . import cache, checks
from .checks import FieldError
from .errors import Cancelled, ChoreoError, HierarchyMismatch, LibraryError
from .fileio import atomic_write_bytes, load_npz_mapped
from .motion.bvh import read_bvh
from .motion.features import intensity, kinematic_beats, link_directions, shape_descriptor
from .motion.kinematics import drop_static_root, joint_positions, resample
from .motion.roles import find_roles, mirror_pairs
from .motion.skeleton import Motion, Skeleton
from .music.analysis import analyze_song
from .music.beats import resolve_tracker
from .motion.perceptual import motion_features
from .music.audio import SAMPLE_RATE, load_audio
from .music.features import N_FEATURES, TZ_NAMES, beat_windows, song_frame_features, tzanetakis_features
from .music.grid import BarGrid, grid_from_tempo, make_grid
from .plan import Placement
from .quality import library_foot_skating
from .transitions import library_graph

AUDIO_EXTENSIONS = (".wav", ".flac", ".ogg", ".mp3")
# library-2: each dance keeps the 30-D frame features of its own music (music similarity)
# library-3: link rates at a segment's ends by one-sided differences inside it; peak-based roughness
# library-4: each segment's 30 Tzanetakis music features and 37 perceptual motion features
LIBRARY_VERSION = b"library-4"
# files; below this, starting worker processes (about 4 s each for their imports and librosa's
# just-in-time compilation) costs more than it saves: the 8-file demo takes 6.6 s in one process, 7.1 s in two
PARALLEL_FROM = 16
# squared shape distances kept per segment (``Library.least_shape_distance``): a bar's feedback
# rounds ask again for every segment shown in its earlier rounds (about 400 rows at 20,000 segments)
SHAPE_ROWS_BYTES = 64 << 20
Progress = Callable[[float, str], None]
log = logging.getLogger("choreo")


class StoredMotion(Motion):
    """A dance's motion as a library file holds it: its rotations and root path are memory-mapped
    views of the file, and the full translations (root path + bone offsets) are made when first
    read, so opening a library reads no motion at all."""

    def __init__(self, skeleton: Skeleton, fps: float, rotations: np.ndarray,
                 translations: np.ndarray | None = None, *, root: np.ndarray | None = None) -> None:
        self.skeleton, self.fps, self.rotations = skeleton, fps, rotations
        self._translations, self._root = translations, root

    @property
    def translations(self) -> np.ndarray:
        if self._translations is None:
            t = np.broadcast_to(self.skeleton.offsets, (len(self._root), self.skeleton.n_joints, 3)).copy()
            t[:, 0] = self._root
            self._translations = t
        return self._translations

    @property
    def root_pos(self) -> np.ndarray:
        return self._root if self._translations is None else self._translations[:, 0]

    def frames(self, start: int, stop: int, step: int = 1) -> Motion:
        if self._translations is not None:
            return super().frames(start, stop, step)
        return StoredMotion(self.skeleton, self.fps, self.rotations[start:stop:step], root=self._root[start:stop:step])


@dataclass
class Dance:
    """One imported dance on the library's reference skeleton, with its bar grid."""

    name: str
    motion: Motion
    grid: BarGrid
    has_music: bool
    mirrored: bool = False
    tags: dict = field(default_factory=dict)
    music_frames: np.ndarray | None = None  # [F, 30] at core.music.features.frame_rate(); frame 0 = audio time 0
    music_offset: float = 0.0  # seconds of audio before motion frame 0 (the JSON's audio_offset)


@dataclass(frozen=True)
class Segment:
    """One bar of one dance: frames [start, stop) of dance ``dance``."""

    id: str
    dance: int
    bar: int
    start: int
    stop: int
    duration: float


@dataclass
class SegmentFeatures:
    """Per-segment feature arrays, row m for segment m.

    intensity [M] mean W(f); climax [M] mean A'_s of the source bar; rms [M] mean
    RMS of the source bar; duration [M] s; entry_dir, entry_rate, exit_dir,
    exit_rate [M, L, 3] link directions and their rates at the first and last
    frame; shape [M, D] descriptor for similarity; music [M, 30] the Tzanetakis
    features of the source bar's music (NaN without music,
    ``core.music.features.TZ_NAMES``); motion [M, 37] the perceptual motion
    features (``core.motion.perceptual.MOTION_NAMES``); sim_scale: the median
    squared shape distance, which sets how fast Sim falls.
    """

    intensity: np.ndarray
    climax: np.ndarray
    rms: np.ndarray
    duration: np.ndarray
    entry_dir: np.ndarray
    entry_rate: np.ndarray
    exit_dir: np.ndarray
    exit_rate: np.ndarray
    shape: np.ndarray
    music: np.ndarray
    motion: np.ndarray
    sim_scale: float


@dataclass
class Library:
    skeleton: Skeleton
    roles: dict[str, int]
    fps: float
    dances: list[Dance]
    segments: list[Segment]
    features: SegmentFeatures
    source: str = ""
    build: dict = field(default_factory=dict)  # build_library's options, to rebuild from ``source``
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (file, why) left out of the import
    foot_skating: float | None = None  # ``core.quality.library_foot_skating``, measured once
    standing: np.ndarray | None = None  # [2, 2] ``core.stitch.library_standing``, measured once
    knees: np.ndarray | None = None  # ``core.stitch.library_knees``, measured once (not kept in the file)

    def __post_init__(self) -> None:
        self._by_id = {s.id: i for i, s in enumerate(self.segments)}
        self._shape_sq = (self.features.shape ** 2).sum(1)  # once: a feedback round asks Sim many times
        self._shape_rows: OrderedDict[int, np.ndarray] = OrderedDict()  # segment -> its distances to all
        self._shape_rows_lock = threading.Lock()  # searches may run on a worker thread

    def __len__(self) -> int:
        return len(self.segments)

    def index(self, segment_id: str) -> int:
        try:
            return self._by_id[segment_id]
        except KeyError:
            raise LibraryError(f"no segment '{segment_id}' in the library") from None

    def clip(self, m: int) -> Motion:
        s = self.segments[m]
        return self.dances[s.dance].motion.frames(s.start, s.stop)

    def dance_of(self, m: int) -> Dance:
        return self.dances[self.segments[m].dance]

    def dance_index(self, name: str, mirrored: bool = False) -> int:
        for i, d in enumerate(self.dances):
            if d.name == name and d.mirrored == mirrored:
                return i
        raise LibraryError(f"no dance '{name}'{' (mirrored)' if mirrored else ''} in the library")

    def segment_span(self, m: int) -> tuple[float, float]:
        """Source seconds [start, end) of segment m in its dance."""
        s = self.segments[m]
        return s.start / self.fps, s.stop / self.fps

    def segment_placement(self, m: int, start: float, end: float, pinned: bool = False,
                          cost: dict | None = None) -> Placement:
        """Segment m stretched uniformly onto the song span [start, end)."""
        s = self.segments[m]
        d = self.dances[s.dance]
        a, b = self.segment_span(m)
        return Placement(float(start), float(end), d.name, d.mirrored, a, b, segment=s.id, pinned=pinned,
                         cost=dict(cost or {}))

    def pose_features(self, dances: np.ndarray, times: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Link directions and rates [n, L, 3] of dance ``dances[i]`` at source seconds ``times[i]``
        (what the connect cost compares at a join); one forward-kinematics pass for all.

        ``side`` "entry" takes the rate from the frame after (a placement starting
        there), "exit" from the frame before (one ending there), as the library's features do."""
        dances = np.broadcast_to(np.asarray(dances, int), np.shape(times))
        t = np.asarray(times, float)
        dt = 1.0 / self.fps
        J = self.skeleton.n_joints
        rotations, translations = np.zeros((len(t), 3, J, 4)), np.zeros((len(t), 3, J, 3))
        for d in np.unique(dances):
            sel = dances == d
            around = resample(self.dances[d].motion, np.stack([t[sel] - dt, t[sel], t[sel] + dt], axis=1).ravel())
            rotations[sel] = around.rotations.reshape(-1, 3, J, 4)
            translations[sel] = around.translations.reshape(-1, 3, J, 3)
        frames = Motion(self.skeleton, self.fps, rotations.reshape(-1, J, 4), translations.reshape(-1, J, 3))
        v, _ = link_directions(joint_positions(frames), self.roles, self.fps)
        v = v.reshape(len(t), 3, *v.shape[1:])
        rate = v[:, 2] - v[:, 1] if side == "entry" else v[:, 1] - v[:, 0]
        return v[:, 1], rate / dt


    def similarity(self, rows: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        """Sim [len(rows), len(cols)] in [0, 1]: exp(-|shape_a - shape_b|^2 / sim_scale)."""
        return self.similarity_of(self.shape_distance(rows, cols))

    def shape_distance(self, rows: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        """|shape_a - shape_b|^2 [len(rows), len(cols)] (every segment without ``cols``)."""
        shape, sq = self.features.shape, self._shape_sq
        b, b_sq = (shape, sq) if cols is None else (shape[cols], sq[cols])
        return sq[rows][:, None] + b_sq[None, :] - 2 * shape[rows] @ b.T

    def least_shape_distance(self, rows) -> np.ndarray:
        """min over segments a in ``rows`` (not empty) of |shape_a - shape_b|^2, [M] for every b.
        Each row's distances are kept (least recently used dropped past SHAPE_ROWS_BYTES), so
        a later call computes only the rows it has not seen."""
        rows = np.unique(np.asarray(rows, int)).tolist()
        with self._shape_rows_lock:
            kept = self._shape_rows
            missing = [r for r in rows if r not in kept]
            if missing:
                for r, d in zip(missing, self.shape_distance(np.array(missing))):
                    kept[r] = d.copy()  # a row of its own, so dropping it frees it
            least = None
            for r in rows:
                kept.move_to_end(r)
                least = kept[r].copy() if least is None else np.minimum(least, kept[r], out=least)
            while len(kept) > max(len(rows), SHAPE_ROWS_BYTES // (8 * max(len(self), 1))):
                kept.popitem(last=False)
        return least

    def similarity_of(self, d2: np.ndarray) -> np.ndarray:
        """Sim of squared shape distances ``d2`` (any shape): decreasing in them."""
        return np.exp(-np.maximum(d2, 0) / self.features.sim_scale)


def tag_mask(lib: Library, tags: dict[str, str]) -> np.ndarray:
    """[M] bool: segments whose dance carries every ``key: value`` of ``tags``."""
    keep = np.array([all(str(d.tags.get(k)) == str(v) for k, v in tags.items()) for d in lib.dances])
    if not keep.any():
        have = sorted({f"{k}={v}" for d in lib.dances for k, v in d.tags.items()})
        raise LibraryError(f"no dance of the library has the tags {', '.join(f'{k}={v}' for k, v in tags.items())}"
                           f"; tags present: {', '.join(have) or 'none'}")
    return keep[np.array([s.dance for s in lib.segments], int)]


def _audio_of(bvh: Path, present: set[str]) -> Path | None:
    """The dance's own music: the file of its name with an audio extension, if any (``present``:
    the names of the files in its folder, listed once rather than a stat per name tried)."""
    return next((bvh.parent / name for name in (bvh.stem + ext for ext in AUDIO_EXTENSIONS + tuple(
        e.upper() for e in AUDIO_EXTENSIONS)) if name in present), None)


def _sidecar(bvh: Path, present: set[str]) -> tuple[Path | None, dict]:
    audio = _audio_of(bvh, present)
    meta_path = bvh.with_suffix(".json")
    if meta_path.name not in present:
        return audio, {}
    try:
        meta = json.loads(meta_path.read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise LibraryError(f"{meta_path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise LibraryError(f"{meta_path}: not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise LibraryError(f"{meta_path}: not valid JSON ({exc})") from None
    try:
        return audio, check_sidecar(meta)
    except FieldError as exc:
        raise LibraryError(f"{meta_path}: {exc}") from None


def check_sidecar(meta) -> dict:
    """A dance's JSON with every field checked (FieldError naming the field otherwise)."""
    if not isinstance(meta, dict):
        raise FieldError("must hold a JSON object")
    known = {"beats_per_bar", "first_downbeat", "bpm", "audio_offset", "tags"}
    unknown = sorted(set(meta) - known)
    if unknown:
        raise FieldError(f"unknown field '{unknown[0]}' (known: {', '.join(sorted(known))})")
    out = {}
    if "beats_per_bar" in meta:
        out["beats_per_bar"] = checks.integer(meta["beats_per_bar"], "beats_per_bar", *checks.BEATS_PER_BAR)
    if "bpm" in meta:
        out["bpm"] = checks.number(meta["bpm"], "bpm", *checks.BPM)
    for key in ("first_downbeat", "audio_offset"):
        if key in meta:
            out[key] = checks.number(meta[key], key, -3600.0, 3600.0)
    if "tags" in meta:
        out["tags"] = checks.string_map(meta["tags"], "tags")
    return out


def _on_reference(motion: Motion, ref: Skeleton, fps: float) -> Motion:
    """Carry a dance over to the reference skeleton and frame rate, standing on y = 0."""
    if abs(motion.fps - fps) > 1e-6:
        times = np.arange(int(np.floor(motion.duration * fps))) / fps
        motion = resample(motion, times)
    root = motion.translations[:, 0] * (ref.scale() / motion.skeleton.scale())
    translations = np.broadcast_to(ref.offsets, motion.translations.shape).copy()
    translations[:, 0] = root
    moved = Motion(ref, fps, motion.rotations, translations)
    roles = find_roles(ref)
    pos = joint_positions(moved)
    feet = pos[:, [roles[k] for k in ("left_foot", "right_foot", "left_toe", "right_toe")], 1]
    translations[:, 0, 1] -= np.percentile(feet.min(axis=1), 2)
    return moved


MIRROR_TOLERANCE = 0.10  # relative difference of a left bone and its mirrored right partner


def skeleton_asymmetry(sk: Skeleton, partner: np.ndarray, flip: np.ndarray) -> tuple[float, str]:
    """The largest relative difference between a bone and its mirrored partner, and that bone's name."""
    mirrored = sk.offsets[partner] * flip
    size = np.maximum(np.linalg.norm(sk.offsets, axis=1), np.linalg.norm(mirrored, axis=1))
    rel = np.linalg.norm(sk.offsets - mirrored, axis=1) / np.maximum(size, 1e-3 * sk.scale())
    j = int(np.argmax(rel))
    return float(rel[j]), sk.names[j]


def mirror_motion(motion: Motion) -> Motion:
    """The left-right mirror image of a motion.

    The rest skeleton must be mirror-symmetric within MIRROR_TOLERANCE per bone
    (real captures are a little lopsided); the mirror image plays on the same
    skeleton, and a skeleton that is not exactly symmetric is reported in the log.
    """
    sk = motion.skeleton
    roles = find_roles(sk)
    partner = mirror_pairs(sk)
    rest = np.zeros((sk.n_joints, 3))
    for j in range(1, sk.n_joints):
        rest[j] = rest[sk.parents[j]] + sk.offsets[j]
    axis = int(np.argmax(np.abs(rest[roles["left_hip"]] - rest[roles["right_hip"]])))
    flip = np.ones(3)
    flip[axis] = -1
    asymmetry, bone = skeleton_asymmetry(sk, partner, flip)
    if asymmetry > MIRROR_TOLERANCE:
        raise LibraryError(f"mirroring needs a left-right symmetric rest skeleton: bone '{bone}' differs from its "
                           f"mirrored partner by {asymmetry:.0%} (at most {MIRROR_TOLERANCE:.0%})")
    if asymmetry > 1e-3:
        log.warning("mirroring a skeleton whose sides differ by up to %.1f %% (bone '%s')", 100 * asymmetry, bone)
    qflip = np.append(-flip, 1.0)  # reflection M R M keeps the vector part's component along the axis
    rotations = motion.rotations[:, partner] * qflip
    translations = motion.translations[:, partner] * flip
    return replace(motion, rotations=rotations, translations=translations)


def _dance_grid(name: str, motion: Motion, audio: Path | None, meta: dict, bpm: float | None,
                beats_per_bar: int | None) -> tuple[BarGrid, np.ndarray | None, np.ndarray | None]:
    """The dance's bar grid in motion time, with per-bar climax and RMS when it has music.

    The meter: the JSON's, else ``beats_per_bar``, else the one detected in the music (4 without music).
    """
    bpb = meta.get("beats_per_bar", beats_per_bar)
    offset = meta.get("audio_offset", 0.0)
    first = meta.get("first_downbeat")
    tempo = meta.get("bpm", bpm)
    if audio is not None:
        song = analyze_song(audio, bpb, None if first is None else float(first) + offset, tempo)
        grid = make_grid(song.grid.beats - offset, song.grid.beats_per_bar, song.grid.first_downbeat)
        return grid, song.bar_climax, song.bar_rms
    bpb = bpb or 4
    if tempo is None:
        pos = joint_positions(motion)
        tempo = estimate_motion_tempo(pos, motion.fps, motion.skeleton.scale())
        if tempo is None:
            raise LibraryError(f"{name}: no music, no bpm, and no steady kinematic beat to take a tempo from")
    bar = 60.0 / float(tempo) * bpb
    if motion.duration < bar:
        raise LibraryError(f"{name}: {motion.n_frames} frames = {motion.duration:.2f} s, shorter than one bar "
                           f"({bpb} beats) at {float(tempo):g} bpm")
    grid = grid_from_tempo(float(tempo), motion.duration, bpb, float(first or 0.0))
    return grid, None, None


def estimate_motion_tempo(positions: np.ndarray, fps: float, scale: float) -> float | None:
    """Tempo (bpm) of a motion from its kinematic beats, or None when it has none.

    The onset-like envelope is the deceleration of the mean joint speed; librosa's
    tempo estimator then reads it as it reads an audio onset envelope.
    """
    import librosa
    from .motion.features import mean_speed
    speed = mean_speed(positions, fps, scale)
    envelope = np.maximum(-np.gradient(speed), 0)
    if envelope.max() <= 0 or len(kinematic_beats(positions, fps, scale)) < 4:
        return None
    tempo = librosa.feature.tempo(onset_envelope=envelope, sr=fps, hop_length=1, start_bpm=110)
    return float(np.atleast_1d(tempo)[0])


def _cut(dance_index: int, name: str, grid: BarGrid, n_frames: int, fps: float, suffix: str) -> list[Segment]:
    bars = grid.bars
    start = np.round(bars[:, 0] * fps).astype(int)
    stop = np.round(bars[:, 1] * fps).astype(int)
    ok = (start >= 0) & (stop <= n_frames) & (stop - start >= 4)
    return [Segment(f"{name}:{k}{suffix}", dance_index, int(k), int(start[k]), int(stop[k]),
                    float(bars[k, 1] - bars[k, 0])) for k in np.flatnonzero(ok)]


def _dance_features(dance: Dance, segs: list[Segment], roles: dict[str, int], bar_climax: np.ndarray | None,
                    bar_rms: np.ndarray | None, audio: Path | None) -> dict[str, np.ndarray]:
    motion = dance.motion
    scale = motion.skeleton.scale()
    pos = joint_positions(motion)
    w = intensity(pos, roles, motion.fps, scale)
    v, _ = link_directions(pos, roles, motion.fps)
    start = np.array([s.start for s in segs])
    stop = np.array([s.stop for s in segs])
    bars = np.array([s.bar for s in segs])
    csum = np.concatenate([[0.0], np.cumsum(w)])
    mean_w = (csum[stop] - csum[start]) / (stop - start)
    # rates at the ends from frames inside the segment: the frame after it is not what follows it in a dance
    entry_rate = (v[start + 1] - v[start]) * motion.fps
    exit_rate = (v[stop - 1] - v[stop - 2]) * motion.fps
    out = {"intensity": mean_w, "duration": np.array([s.duration for s in segs]),
           "entry_dir": v[start], "entry_rate": entry_rate, "exit_dir": v[stop - 1], "exit_rate": exit_rate,
           "shape": np.stack([shape_descriptor(pos[a:b], roles, scale) for a, b in zip(start, stop)]),
           "motion": motion_features(pos, roles, motion.fps, scale, start, stop)}
    if audio is not None:
        spans = np.stack([start, stop], axis=1) / motion.fps + dance.music_offset
        out["music"] = tzanetakis_features(load_audio(audio), SAMPLE_RATE, spans,
                                           beat_windows(spans, dance.grid.beats + dance.music_offset))
    else:
        out["music"] = np.full((len(segs), len(TZ_NAMES)), np.nan)
    if bar_climax is not None:
        out["climax"], out["rms"] = bar_climax[bars], bar_rms[bars]
    else:
        out["climax"], out["rms"] = np.full(len(segs), np.nan), np.full(len(segs), np.nan)
    return out


def _import_file(f: Path, audio: Path | None, meta: dict, ref: Skeleton, reference: str, fps: float,
                 bpm: float | None, beats_per_bar: int | None, mirror: bool) -> list[tuple[Dance, list[Segment], dict]]:
    """One dance file on the reference skeleton (and its mirror image), cut into bars, with their
    features (the caller numbers the dances). Runs in a worker process."""
    try:
        motion = drop_static_root(read_bvh(f))
        if (diff := ref.same_hierarchy(motion.skeleton)) is not None:
            raise HierarchyMismatch(f"{f}: its hierarchy differs from {reference}'s: {diff}")
        motion = _on_reference(motion, ref, fps)
        grid, climax, rms = _dance_grid(f.name, motion, audio, meta, bpm, beats_per_bar)
    except HierarchyMismatch:
        raise
    except ChoreoError as exc:
        raise LibraryError(str(exc) if str(f) in str(exc) else f"{f}: {exc}") from None
    roles = find_roles(ref)
    music = song_frame_features(audio) if audio is not None else None
    variants = [(motion, False)] + ([(mirror_motion(motion), True)] if mirror else [])
    out = []
    for variant, mirrored in variants:
        dance = Dance(f.stem, variant, grid, audio is not None, mirrored, meta.get("tags", {}),
                      music, float(meta.get("audio_offset", 0.0)))
        segs = _cut(len(out), f.stem, grid, variant.n_frames, fps, "m" if mirrored else "")
        if segs:
            out.append((dance, segs, _dance_features(dance, segs, roles, climax, rms, audio)))
    return out


def _worker_start() -> None:
    """In an import worker: processes the analysis starts (madmom's RNN pool) fork from it, as
    they would from a plain process; spawned ones would import madmom without its version shim."""
    import multiprocessing
    multiprocessing.set_start_method("fork", force=True)


def _import_or_error(*job) -> list[tuple] | ChoreoError:
    """``_import_file``, or the file's error (named) as a value, so one bad file stops nothing."""
    try:
        return _import_file(*job)
    except (LibraryError, HierarchyMismatch) as exc:
        return exc


def _import_files(jobs: list[tuple], progress: Progress, cancelled: Callable[[], bool] | None,
                  workers: int) -> list[list[tuple] | ChoreoError]:
    """``_import_file`` of every job, in order, on ``workers`` processes (in this one for a single
    worker), a file's error in its place; Cancelled as soon as ``cancelled()`` says so between files."""
    names = [job[0].name for job in jobs]
    if workers <= 1:
        results = []
        for n, job in enumerate(jobs):
            if cancelled is not None and cancelled():
                raise Cancelled("the import was cancelled")
            progress(0.9 * n / len(jobs), f"importing {names[n]}")
            results.append(_import_or_error(*job))
        return results
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    # fresh interpreters, not forks: the studio calls this from a thread of a Qt application
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_worker_start) as pool:
        futures = {pool.submit(_import_or_error, *job): n for n, job in enumerate(jobs)}
        results: list = [None] * len(jobs)
        pending = set(futures)
        progress(0.0, f"importing {len(jobs)} files on {workers} processes")
        while pending:
            finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            if cancelled is not None and cancelled():
                pool.shutdown(wait=False, cancel_futures=True)
                raise Cancelled("the import was cancelled")
            for future in finished:
                results[futures[future]] = future.result()
            if finished:
                done = len(jobs) - len(pending)
                progress(0.9 * done / len(jobs), f"imported {done} of {len(jobs)} files")
        return results


def _folder_files(folder: Path) -> tuple[set[str], list[tuple[str, str]]]:
    """The names of the files in ``folder``, and (path, why) of each ``.bvh`` entry that cannot be
    read as one (a link to nothing, a loop of links, a folder named so)."""
    present, unreadable = set(), []
    for entry in os.scandir(folder):
        dance = Path(entry.name).suffix.lower() == ".bvh"
        try:
            if entry.is_file():
                present.add(entry.name)
            elif dance:
                what = "a link to a file that is not there" if entry.is_symlink() and not os.path.exists(entry.path) \
                    else "not a file"
                unreadable.append((entry.path, f"{entry.path}: {what}"))
        except OSError as exc:
            if dance:
                unreadable.append((entry.path, f"{entry.path}: {exc.strerror or exc}"))
    return present, unreadable


def build_library(folder: str | os.PathLike, bpm: float | None = None, mirror: bool = False,
                  beats_per_bar: int | None = None, progress: Progress | None = None,
                  use_cache: bool = True, cancelled: Callable[[], bool] | None = None,
                  strict: bool = False) -> Library:
    """Import every ``*.bvh`` of ``folder`` (see the module docstring for the format).

    beats_per_bar : the meter of dances whose JSON gives none; None detects it from their music
    cancelled : asked between files; when it says True the import stops with ``Cancelled``
    strict : a file that cannot be imported stops the import (LibraryError naming it);
        otherwise it is left out, logged and listed in ``Library.skipped``, and only a folder
        with nothing importable is refused

    Folders of PARALLEL_FROM files or more are imported on every core (one process per core).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LibraryError(f"{folder}: not a folder")
    present, unreadable = _folder_files(folder)
    files = sorted(folder / name for name in present if Path(name).suffix.lower() == ".bvh")
    if unreadable and strict:
        raise LibraryError(unreadable[0][1])
    if not files:
        raise LibraryError(f"{folder}: holds no .bvh files" if not unreadable else _nothing_imported(folder, unreadable))
    report = progress or (lambda f, m: None)
    key_parts = [LIBRARY_VERSION, json.dumps([bpm, mirror, beats_per_bar, resolve_tracker(), strict]).encode()]
    for f in files:
        audio, meta = _audio_of(f, present), f.with_suffix(".json")
        key_parts += [f.name.encode(), f] + ([audio] if audio else []) + ([meta] if meta.name in present else [])
    key = cache.remembered_key(*key_parts)
    cached = cache.cache_dir() / "libraries" / f"{key}.npz"
    if use_cache and cached.is_file():
        try:
            lib = load_library(cached)
            # the same dances imported from another folder: what was skipped is named in this one
            built_from = lib.source
            lib.skipped = unreadable + [(str(folder / Path(f).name), why.replace(built_from, str(folder))
                                         if built_from else why) for f, why in lib.skipped if Path(f).name in present]
            lib.source = str(folder)
            if lib.standing is None:  # cached before imports kept them: measured once more, and kept
                from .stitch import library_standing
                library_standing(lib)
                try:
                    save_library(cached, lib)
                except OSError:
                    pass  # a read-only cache only costs speed
            library_graph(lib, lambda f, m: report(0.9 + 0.1 * f, m))
            report(1.0, "loaded from cache")
            return lib
        except LibraryError:
            pass

    skipped: list[tuple[str, str]] = list(unreadable)

    def skip(f: Path, exc: Exception) -> None:
        if strict:
            raise exc
        skipped.append((str(f), str(exc)))

    readable = []
    for f in files:
        try:
            readable.append((f, *_sidecar(f, present)))
        except LibraryError as exc:
            skip(f, exc)
    reference = None
    for f, _, _ in readable:  # the first dance that reads as a humanoid sets the skeleton
        try:
            first = drop_static_root(read_bvh(f))
            roles = find_roles(first.skeleton)
            reference = f
            break
        except ChoreoError as exc:
            skip(f, LibraryError(str(exc) if str(f) in str(exc) else f"{f}: {exc}"))
    if reference is None:
        raise LibraryError(_nothing_imported(folder, skipped))
    ref, fps = first.skeleton, first.fps
    jobs = [(f, audio, meta, ref, reference.name, fps, bpm, beats_per_bar, mirror)
            for f, audio, meta in readable if str(f) not in dict(skipped) and f >= reference]
    workers = min(os.cpu_count() or 1, len(jobs)) if len(jobs) >= PARALLEL_FROM else 1
    dances: list[Dance] = []
    segments: list[Segment] = []
    parts: list[dict[str, np.ndarray]] = []
    for job, result in zip(jobs, _import_files(jobs, report, cancelled, workers)):
        if isinstance(result, ChoreoError):
            skip(job[0], result)
            continue
        for dance, segs, features in result:
            segments += [replace(s, dance=len(dances)) for s in segs]
            dances.append(dance)
            parts.append(features)
    if not dances:
        raise LibraryError(_nothing_imported(folder, skipped))
    if len(segments) < 2:
        raise LibraryError(f"{folder}: yields {len(segments)} bar segments; at least 2 are needed")
    lib = Library(ref, roles, fps, dances, segments, _assemble(parts), str(folder),
                  {"bpm": bpm, "mirror": mirror, "beats_per_bar": beats_per_bar}, sorted(skipped))
    library_foot_skating(lib)  # the quality report's baseline, kept in the file
    from .stitch import library_standing  # (stitch reads libraries)
    library_standing(lib)  # kept in the file too: 0.3 s of every stitch's first at 910 dances
    if use_cache:
        save_library(cached, lib)
    # the joins do not depend on the song: computed (and cached) once, as part of the import
    library_graph(lib, lambda f, m: report(0.9 + 0.1 * f, m))
    report(1.0, f"{len(segments)} segments from {len(files) + len(unreadable) - len(skipped)} files"
                + (f", {len(skipped)} skipped" if skipped else ""))
    return lib


def _nothing_imported(folder: Path, skipped: list[tuple[str, str]]) -> str:
    return f"{folder}: none of its .bvh files could be imported:\n" + "\n".join(f"  {why}" for _, why in skipped)


def _assemble(parts: list[dict[str, np.ndarray]]) -> SegmentFeatures:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    # Bars without music take their climax from movement energy, the paper's premise being
    # that the two follow each other; RMS likewise.
    w_norm = cat["intensity"] / max(cat["intensity"].max(), 1e-12)
    for k in ("climax", "rms"):
        missing = np.isnan(cat[k])
        if missing.any():
            top = np.nanmax(cat[k]) if (~missing).any() else 1.0
            cat[k][missing] = w_norm[missing] * top
    shape = cat["shape"]
    rng = np.random.default_rng(0)
    sample = shape[rng.choice(len(shape), size=min(len(shape), 400), replace=False)]
    d2 = ((sample[:, None] - sample[None]) ** 2).sum(-1)
    sim_scale = float(np.median(d2[np.triu_indices(len(sample), 1)])) if len(sample) > 1 else 1.0
    return SegmentFeatures(sim_scale=max(sim_scale, 1e-9), **cat)


def save_library(path: str | os.PathLike, lib: Library) -> None:
    """Write a library file (a NumPy .npz with a JSON header), atomically."""
    import io
    sk = lib.skeleton
    meta = {"version": LIBRARY_VERSION.decode(), "fps": lib.fps, "roles": lib.roles, "source": lib.source,
            "skeleton": {"names": sk.names, "parents": sk.parents.tolist(), "offsets": sk.offsets.tolist(),
                         "channels": [list(c) for c in sk.channels],
                         "end_sites": {str(k): v.tolist() for k, v in sk.end_sites.items()}},
            "dances": [{"name": d.name, "frames": d.motion.n_frames, "has_music": d.has_music,
                        "mirrored": d.mirrored, "tags": d.tags, "beats_per_bar": d.grid.beats_per_bar,
                        "first_downbeat": d.grid.first_downbeat} for d in lib.dances],
            "segments": [[s.id, s.dance, s.bar, s.start, s.stop, s.duration] for s in lib.segments],
            "sim_scale": lib.features.sim_scale, "build": lib.build, "skipped": lib.skipped,
            "foot_skating": lib.foot_skating,
            "standing": None if lib.standing is None else np.asarray(lib.standing, float).tolist(),
            "music": [{"frames": 0 if d.music_frames is None else len(d.music_frames), "offset": d.music_offset,
                       "present": d.music_frames is not None} for d in lib.dances]}
    arrays = {k: v for k, v in lib.features.__dict__.items() if isinstance(v, np.ndarray)}
    arrays["rotations"] = np.concatenate([d.motion.rotations for d in lib.dances]).astype(np.float32)
    arrays["root"] = np.concatenate([d.motion.translations[:, 0] for d in lib.dances])
    arrays["beats"] = np.concatenate([d.grid.beats for d in lib.dances])
    arrays["n_beats"] = np.array([len(d.grid.beats) for d in lib.dances])
    arrays["music_frames"] = np.concatenate([np.zeros((0, N_FEATURES), np.float32)]
                                            + [d.music_frames for d in lib.dances if d.music_frames is not None])
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def open_library(path: str | os.PathLike, progress: Progress | None = None) -> Library:
    """A library file, or a folder of dances imported on the fly (cached)."""
    p = Path(path)
    if p.is_dir():
        return build_library(p, progress=progress)
    return load_library(p, progress)


def load_library(path: str | os.PathLike, progress: Progress | None = None) -> Library:
    """Read a library file written by ``save_library``.

    A file of an older format is rebuilt from the folder it was built from, when
    that folder is still there (and saved back in place); otherwise refused.
    """
    path = Path(path)
    try:
        arrays = load_npz_mapped(path)
        meta = json.loads(arrays.pop("meta").tobytes().decode())
        if not isinstance(meta, dict):
            raise ValueError("its header is not an object")
    except (OSError, ValueError, KeyError, EOFError, UnicodeDecodeError, zipfile.BadZipFile) as exc:
        raise LibraryError(f"{path}: not a Choreo Studio library ({exc})") from None
    if meta.get("version") != LIBRARY_VERSION.decode():
        if _format_number(meta.get("version")) > _format_number(LIBRARY_VERSION.decode()):
            raise LibraryError(f"{path}: library format {meta.get('version')} was made by a newer Choreo Studio "
                               f"(this one reads {LIBRARY_VERSION.decode()}); the file is left as it is")
        return _rebuild(path, meta, progress)
    try:
        return _library_from(path, arrays, meta)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise LibraryError(f"{path}: a damaged Choreo Studio library ({type(exc).__name__}: {exc}); "
                           "import its dances again") from None


def _library_from(path: Path, arrays: dict, meta: dict) -> Library:
    s = meta["skeleton"]
    sk = Skeleton(s["names"], np.array(s["parents"], dtype=int), np.array(s["offsets"]),
                  [tuple(c) for c in s["channels"]], {int(k): np.array(v) for k, v in s["end_sites"].items()})
    fps = float(meta["fps"])
    rotations, root = arrays.pop("rotations"), arrays.pop("root")
    beats, n_beats = arrays.pop("beats"), arrays.pop("n_beats")
    frame_ends = np.cumsum([d["frames"] for d in meta["dances"]])
    # views of the file must cover exactly what the header says, or a dance would silently shrink
    if rotations.shape != (frame_ends[-1], sk.n_joints, 4) or root.shape != (frame_ends[-1], 3):
        raise ValueError(f"motion arrays {rotations.shape} and {root.shape} do not hold "
                         f"{frame_ends[-1]} frames of {sk.n_joints} joints")
    beat_ends = np.cumsum(n_beats)
    music_frames, music = arrays.pop("music_frames"), meta["music"]
    music_ends = np.cumsum([m["frames"] for m in music])
    dances = []
    for i, d in enumerate(meta["dances"]):
        a, b = (frame_ends[i - 1] if i else 0), frame_ends[i]
        grid = BarGrid(beats[(beat_ends[i - 1] if i else 0):beat_ends[i]], d["beats_per_bar"], d["first_downbeat"])
        frames = music_frames[music_ends[i] - music[i]["frames"]:music_ends[i]] if music[i]["present"] else None
        dances.append(Dance(d["name"], StoredMotion(sk, fps, rotations[a:b], root=root[a:b]), grid,
                            d["has_music"], d["mirrored"], d["tags"], frames, float(music[i]["offset"])))
    segments = [Segment(i, int(dn), int(bar), int(a), int(b), float(du)) for i, dn, bar, a, b, du in meta["segments"]]
    short = [k for k, v in arrays.items() if len(v) != len(segments)]
    if short:
        raise ValueError(f"feature '{short[0]}' has {len(arrays[short[0]])} rows for {len(segments)} segments")
    features = SegmentFeatures(sim_scale=float(meta["sim_scale"]), **arrays)
    return Library(sk, {k: int(v) for k, v in meta["roles"].items()}, fps, dances, segments, features,
                   meta.get("source", str(path)), dict(meta.get("build") or {}),
                   [tuple(item) for item in meta.get("skipped", [])], _optional_number(meta, "foot_skating"),
                   _optional_heights(meta, "standing"))


def _optional_heights(meta: dict, key: str) -> np.ndarray | None:
    """Heel and toe heights of each foot [2, 2] the header may lack (files written before they were kept)."""
    value = meta.get(key)
    if value is None:
        return None
    try:
        heights = np.array(value, float)
    except (TypeError, ValueError):
        heights = None
    if heights is None or heights.shape != (2, 2) or not np.isfinite(heights).all():
        raise ValueError(f"header field '{key}' is {value!r}, not two feet's heel and toe heights")
    return heights


def _optional_number(meta: dict, key: str) -> float | None:
    """A number the header may lack (files written before it was kept)."""
    value = meta.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ValueError(f"header field '{key}' is {value!r}, not a number")
    return float(value)


def _format_number(version) -> int:
    """4 of "library-4"; 0 for a version that does not say (an older file)."""
    text = str(version or "")
    return int(text.rsplit("-", 1)[1]) if text.startswith("library-") and text.rsplit("-", 1)[1].isdigit() else 0


def _rebuild(path: Path, meta: dict, progress: Progress | None) -> Library:
    """An older library file rebuilt from its source folder, or a LibraryError saying why it cannot be."""
    found, want = meta.get("version"), LIBRARY_VERSION.decode()
    source = Path(str(meta.get("source") or ""))
    if not meta.get("source") or not source.is_dir():
        raise LibraryError(f"{path}: library format {found} is older than {want} and its source folder "
                           f"'{meta.get('source')}' is not there to rebuild it from; import the dances again")
    build = meta.get("build") or {"bpm": None, "mirror": any(d.get("mirrored") for d in meta.get("dances", [])),
                                  "beats_per_bar": (meta.get("dances") or [{}])[0].get("beats_per_bar", 4)}
    log.warning("%s: library format %s is older than %s; rebuilding it from %s", path, found, want, source)
    lib = build_library(source, bpm=build.get("bpm"), mirror=bool(build.get("mirror")),
                        beats_per_bar=build.get("beats_per_bar"), progress=progress)
    save_library(path, lib)
    return lib
