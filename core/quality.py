"""Measurements of a dance: beat metrics, seam quality, foot skating, diversity.

- kinematic beats: local minima of the mean joint speed smoothed over 0.1 s, at
  least 0.1 s apart and dipping by 5 % of the speed's 95th percentile (see
  ``core.motion.features.kinematic_beats``);
- Beat Coverage = kinematic beats / music beats; Beat Hit Rate = kinematic beats
  within ``tolerance`` (0.1 s) of a music beat / kinematic beats (after Lee et al. 2019);
- Beat Alignment Score (AIST++): mean over kinematic beats of exp(-d^2 / (2 sigma^2)),
  d the distance to the nearest music beat, sigma = 0.1 s;
- seam quality: mean joint acceleration and largest per-frame position step at
  segment seams, divided by the same inside segments (1 means seamless); and the seam
  step ratio: the largest joint displacement from a frame to the next within a join
  window of a seam, over the largest of the source frames as the plan plays them;
- whole-dance motion: the largest joint displacement from a frame to the next over the
  frame pairs that do not straddle a seam, over the largest of the source frames as the
  plan plays them (``step_ratios``), and the 99th percentile of the key joints'
  acceleration over the sources' (``acceleration_ratio``); the worst moments say where
  and which joint (``worst_moments``);
- foot skating: mean horizontal speed of a foot while it is in ground contact
  (lower than 3 % of the skeleton's scale above the floor), in scales per second;
- diversity: mean pairwise distance of motion feature vectors across dances.
"""
from __future__ import annotations

import numpy as np

from .motion.features import kinematic_beats
from .motion.kinematics import joint_positions
from .motion.skeleton import Motion

TOLERANCE = 0.1
SIGMA = 0.1
CONTACT_HEIGHT = 0.03
KEY_ROLES = ("pelvis", "head", "left_hand", "right_hand", "left_foot", "right_foot", "left_toe", "right_toe")
WORST_MOMENTS = 5
MOMENT_GAP = 0.5  # s between two worst moments


def _nearest(times: np.ndarray, beats: np.ndarray) -> np.ndarray:
    if len(beats) == 0:
        return np.full(len(times), np.inf)
    return np.abs(times[:, None] - beats[None, :]).min(axis=1)


def beat_metrics(kin_beats: np.ndarray, music_beats: np.ndarray, tolerance: float = TOLERANCE,
                 sigma: float = SIGMA) -> dict[str, float]:
    """Coverage, hit rate and alignment score of kinematic beat times against music beat times (s)."""
    d = _nearest(np.asarray(kin_beats, float), np.asarray(music_beats, float))
    n_kin, n_music = len(kin_beats), len(music_beats)
    return {"beat_coverage": n_kin / n_music if n_music else 0.0,
            "beat_hit_rate": float((d <= tolerance).mean()) if n_kin else 0.0,
            "beat_alignment_score": float(np.exp(-d ** 2 / (2 * sigma ** 2)).mean()) if n_kin else 0.0}


def foot_skating(motion: Motion, roles: dict[str, int], per_frame: bool = False):
    """Mean horizontal foot speed in contact, scales/s (``per_frame``: the [T] curve, 0 without contact)."""
    scale = motion.skeleton.scale()
    positions = joint_positions(motion)
    feet = positions[:, [roles["left_foot"], roles["right_foot"]]]
    toes = positions[:, [roles["left_toe"], roles["right_toe"]]]
    low = np.minimum(feet[..., 1], toes[..., 1])
    contact = low < low.min() + CONTACT_HEIGHT * scale
    speed = np.linalg.norm(np.gradient(feet[..., [0, 2]], axis=0), axis=-1) * motion.fps / scale
    curve = np.where(contact, speed, 0.0).sum(axis=1) / np.maximum(contact.sum(axis=1), 1)
    if per_frame:
        return curve
    return float(speed[contact].mean()) if contact.any() else 0.0


def seam_quality(motion: Motion, seams: np.ndarray) -> dict[str, float]:
    """Joint acceleration and position steps at seams relative to inside segments."""
    pos = joint_positions(motion)
    scale = motion.skeleton.scale()
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean(axis=1) / scale  # [T-1]
    acc = np.linalg.norm(np.diff(pos, 2, axis=0), axis=-1).mean(axis=1) / scale  # [T-2]
    seams = np.asarray(seams, int)
    seams = seams[(seams >= 2) & (seams < motion.n_frames - 1)]
    if len(seams) == 0:
        return {"seam_acceleration_ratio": 1.0, "seam_jump_ratio": 1.0}
    near = np.zeros(len(acc), bool)
    near[np.clip(np.concatenate([seams - 2, seams - 1]), 0, len(acc) - 1)] = True
    jumps = np.zeros(len(step), bool)
    jumps[seams - 1] = True
    return {"seam_acceleration_ratio": float(acc[near].mean() / max(acc[~near].mean(), 1e-12)),
            "seam_jump_ratio": float(step[jumps].max() / max(np.percentile(step[~jumps], 99), 1e-12))}


def joint_steps(positions: np.ndarray) -> np.ndarray:
    """The largest joint displacement [T - 1] from each frame to the next, of positions [T, J, 3]."""
    return np.linalg.norm(np.diff(positions, axis=0), axis=-1).max(axis=1)


def near_seams(n_steps: int, seams: np.ndarray, frames: int) -> np.ndarray:
    """[n_steps] bool: the frame pairs (t, t + 1) within ``frames`` of a seam, the pair that
    straddles it (seam - 1, seam) included."""
    near = np.zeros(n_steps + 1, int)
    seams = np.asarray(seams, int)
    np.add.at(near, np.clip(seams - 1 - frames, 0, n_steps), 1)
    np.add.at(near, np.clip(seams + frames, 0, n_steps), -1)
    return np.cumsum(near)[:n_steps] > 0


def source_steps(positions: np.ndarray, seams: np.ndarray) -> float:
    """The largest joint displacement from one frame to the next of source frames played as a
    plan places them (positions [T, J, 3], the placements cut together at ``seams``), over the
    frame pairs that do not straddle a seam: how fast the sources themselves move."""
    steps = joint_steps(positions)
    inside = np.ones(len(steps), bool)
    seams = np.asarray(seams, int)
    inside[seams[(seams >= 1) & (seams <= len(steps))] - 1] = False
    return float(steps[inside].max()) if inside.any() else 0.0


def seam_step_ratio(positions: np.ndarray, seams: np.ndarray, sources: float, frames: int) -> float:
    """The largest joint displacement from a frame to the next within ``frames`` of a seam, of a
    dance's positions [T, J, 3], over the sources' own largest (``source_steps``): above 1 a
    seam moves a joint faster than any source frame does (a snap)."""
    steps = joint_steps(positions)
    near = near_seams(len(steps), seams, frames)
    return float(steps[near].max() / max(sources, 1e-12)) if near.any() else 0.0


def straddling(n_pairs: int, seams: np.ndarray, order: int = 1) -> np.ndarray:
    """[n_pairs] bool: the frame differences of ``order`` (1: pairs t, t + 1; 2: triples) that
    reach across a seam (a seam at frame s: frame s - 1 and frame s belong to two placements)."""
    out = np.zeros(n_pairs, bool)
    seams = np.asarray(seams, int)
    for k in range(order):
        t = seams - 1 - k
        out[t[(t >= 0) & (t < n_pairs)]] = True
    return out


def step_ratios(positions: np.ndarray, seams: np.ndarray, sources: float) -> np.ndarray:
    """[T - 1, J] each joint's displacement from a frame to the next of a dance's positions
    [T, J, 3], over the largest joint displacement of its source frames as the plan plays them
    (``source_steps``); 0 at the pairs that straddle a seam (the seam step ratio measures those).
    Above 1 a joint moves faster than any joint of the sources ever does: a snap."""
    ratios = np.linalg.norm(np.diff(positions, axis=0), axis=-1) / max(sources, 1e-12)
    ratios[straddling(len(ratios), seams)] = 0.0
    return ratios


def key_accelerations(positions: np.ndarray, key: list[int], fps: float) -> np.ndarray:
    """[T - 2, K] acceleration magnitudes (units/s^2) of the ``key`` joints of positions [T, J, 3]."""
    return np.linalg.norm(np.diff(positions[:, key], 2, axis=0), axis=-1) * fps ** 2


def acceleration_ratio(positions: np.ndarray, sources: np.ndarray, seams: np.ndarray, key: list[int],
                       fps: float) -> float:
    """The 99th percentile of the ``key`` joints' accelerations over the whole dance (positions
    [T, J, 3]) over the same of the sources as the plan plays them (``sources`` [T, J, 3]),
    whose triples across a seam are left out (a cut, not a motion)."""
    dance = key_accelerations(positions, key, fps)
    own = key_accelerations(sources, key, fps)
    own = own[~straddling(len(own), seams, order=2)]
    return float(np.percentile(dance, 99) / max(np.percentile(own, 99), 1e-12))


def worst_moments(ratios: np.ndarray, fps: float, names: list[str], n: int = WORST_MOMENTS,
                  gap: float = MOMENT_GAP) -> list[dict]:
    """The ``n`` largest of ``step_ratios`` [T - 1, J] at least ``gap`` seconds apart, largest
    first: dicts of time (s, the pair's second frame), joint (name) and ratio."""
    per_pair = ratios.max(axis=1)
    order = np.argsort(-per_pair, kind="stable")
    taken: list[int] = []
    for t in order:
        if len(taken) == n or per_pair[t] <= 0:
            break
        if all(abs(int(t) - u) >= gap * fps for u in taken):
            taken.append(int(t))
    return [{"time": (t + 1) / fps, "joint": names[int(np.argmax(ratios[t]))], "ratio": float(per_pair[t])}
            for t in taken]


def motion_quality(motion: Motion, sources: Motion, seams: np.ndarray, source_seams: np.ndarray,
                   roles: dict[str, int]) -> dict:
    """The whole-dance figures of ``motion`` against ``sources`` (the same placements cut
    together at ``source_seams``, at the same frame rate): the largest of its ``step_ratios``,
    the ``acceleration_ratio`` of the key joints and the ``worst_moments``."""
    pos, own = joint_positions(motion), joint_positions(sources)
    T = min(len(pos), len(own))
    pos, own = pos[:T], own[:T]
    ratios = step_ratios(pos, seams, source_steps(own, source_seams))
    key = sorted({roles[r] for r in KEY_ROLES if r in roles})
    return {"largest_step_ratio": float(ratios.max()) if ratios.size else 0.0,
            "acceleration_p99_ratio": acceleration_ratio(pos, own, source_seams, key, motion.fps),
            "worst_moments": worst_moments(ratios, motion.fps, list(motion.skeleton.names))}


def diversity(features: np.ndarray) -> float:
    """Mean pairwise Euclidean distance of feature vectors [N, D]."""
    n = len(features)
    if n < 2:
        return 0.0
    d = np.linalg.norm(features[:, None] - features[None, :], axis=-1)
    return float(d[np.triu_indices(n, 1)].mean())


def evaluate(motion: Motion, roles: dict[str, int], music_beats: np.ndarray,
             seams: np.ndarray | None = None) -> dict[str, float]:
    """All single-dance metrics of ``motion`` against ``music_beats`` (s)."""
    pos = joint_positions(motion)
    kin = kinematic_beats(pos, motion.fps, motion.skeleton.scale()) / motion.fps
    inside = music_beats[(music_beats >= 0) & (music_beats <= motion.duration)]
    out = {"kinematic_beats": int(len(kin)), "music_beats": int(len(inside))}
    out.update(beat_metrics(kin, inside))
    out["foot_skating"] = foot_skating(motion, roles)
    if seams is not None:
        out.update(seam_quality(motion, seams))
    return out


def library_foot_skating(lib) -> float:
    """Mean ``foot_skating`` of the library's own dances on its reference skeleton (kept on the
    library, and in its file: the import measures it)."""
    if lib.foot_skating is None:
        lib.foot_skating = float(np.mean([foot_skating(d.motion, lib.roles) for d in lib.dances]))
    return lib.foot_skating


def played_sources(lib, plan, fps: float | None = None, duration: float | None = None) -> tuple[Motion, np.ndarray]:
    """The plan's source spans played as they are (cut together, no joins, no foot clean-up, at
    the plan's speeds) and their seams: what a dance of that plan compares with."""
    from .stitch import assemble
    return assemble(lib, plan, fps=fps, duration=duration, join="cut", feet=False)


def source_baselines(lib, sources: Motion, seams: np.ndarray) -> dict[str, float]:
    """The foot skating and largest joint step (``source_steps``) of ``played_sources``, and the
    library's own dances' foot skating."""
    return {"foot_skating_sources": foot_skating(sources, lib.roles), "foot_skating_library": library_foot_skating(lib),
            "source_largest_step": source_steps(joint_positions(sources), seams)}


def dance_report(lib, plan, motion: Motion, seams: np.ndarray, music_beats: np.ndarray,
                 duration: float | None = None) -> dict:
    """Every figure of a dance of ``plan`` on ``lib``: ``evaluate``'s, the seam step ratio, the
    whole-dance ``motion_quality`` and the ``source_baselines``; the ``worst_moments`` last."""
    from .stitch import TRANSITION
    sources, source_seams = played_sources(lib, plan, motion.fps, duration or motion.duration)
    report = evaluate(motion, lib.roles, music_beats, seams)
    baselines = source_baselines(lib, sources, source_seams)
    report["seam_step_ratio"] = seam_step_ratio(joint_positions(motion), seams, baselines["source_largest_step"],
                                                int(np.ceil(TRANSITION * motion.fps)))
    whole = motion_quality(motion, sources, seams, source_seams, lib.roles)
    moments = whole.pop("worst_moments")
    report.update(whole)
    report.update(baselines)
    report["worst_moments"] = moments
    return report
