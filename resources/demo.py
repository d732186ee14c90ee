"""The built-in demo: a procedurally authored dance library and a demo song.

Twelve moves on a 20-joint humanoid, each dance a sequence of them at its own
tempo, paired with synthesised music (kick, snare, hi-hat, bass) whose loudness
follows quiet and loud sections; the moves' amplitude follows the same sections,
so a dance's energy follows its music. Generated on first use into the cache.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from core.cache import cache_dir
from core.motion.bvh import write_bvh
from core.motion.skeleton import Motion, Skeleton
from scipy.spatial.transform import Rotation

DEMO_VERSION = "demo-2"
SR = 22050
FPS = 30.0
BEATS_PER_BAR = 4

_JOINTS = [  # name, parent, offset (cm): Y up, facing +Z, the character's left on +X
    ("Hips", None, (0, 95, 0)), ("Spine", "Hips", (0, 12, 0)), ("Chest", "Spine", (0, 14, 0)),
    ("Neck", "Chest", (0, 20, 0)), ("Head", "Neck", (0, 9, 0)),
    ("LeftCollar", "Chest", (4, 17, 0)), ("LeftArm", "LeftCollar", (14, 0, 0)),
    ("LeftForeArm", "LeftArm", (27, 0, 0)), ("LeftHand", "LeftForeArm", (24, 0, 0)),
    ("RightCollar", "Chest", (-4, 17, 0)), ("RightArm", "RightCollar", (-14, 0, 0)),
    ("RightForeArm", "RightArm", (-27, 0, 0)), ("RightHand", "RightForeArm", (-24, 0, 0)),
    ("LeftUpLeg", "Hips", (9, -4, 0)), ("LeftLeg", "LeftUpLeg", (0, -42, 0)),
    ("LeftFoot", "LeftLeg", (0, -41, 0)), ("LeftToe", "LeftFoot", (0, -8, 13)),
    ("RightUpLeg", "Hips", (-9, -4, 0)), ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -41, 0)), ("RightToe", "RightFoot", (0, -8, 13)),
]


def demo_skeleton() -> Skeleton:
    names = [n for n, _, _ in _JOINTS]
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in _JOINTS])
    offsets = np.array([o for *_, o in _JOINTS], dtype=float)
    offsets[0] = 0
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")] + \
               [("Zrotation", "Xrotation", "Yrotation")] * (len(names) - 1)
    ends = {names.index("Head"): np.array([0, 10, 0.0]), names.index("LeftHand"): np.array([8, 0, 0.0]),
            names.index("RightHand"): np.array([-8, 0, 0.0]), names.index("LeftToe"): np.array([0, 0, 5.0]),
            names.index("RightToe"): np.array([0, 0, 5.0])}
    return Skeleton(names, parents, offsets, channels, ends)


def _move(kind: int, b: np.ndarray, e: np.ndarray, side: float) -> tuple[dict, np.ndarray]:
    """Joint angles (degrees, per axis) and root offset (cm) of move ``kind`` at beat phase b [T], energy e [T].

    Extremes fall on the beats (cosines of the beat phase), so the body's speed
    has its minima there, as a dancer's does.
    """
    c1, s1 = np.cos(2 * np.pi * b), np.sin(2 * np.pi * b)
    c2 = np.cos(np.pi * b)  # one cycle per two beats
    z = np.zeros_like(b)
    a = {}  # joint -> (z, x, y)
    root = np.stack([z, z, z], axis=1)
    arm_down = 75.0
    a["LeftArm"] = [-arm_down + z, z, z]
    a["RightArm"] = [arm_down + z, z, z]
    if kind == 0:  # wave: both arms swing up and down
        a["LeftArm"] = [-arm_down + 60 * e * (1 + c1) / 2 * 1.5, z, z]
        a["RightArm"] = [arm_down - 60 * e * (1 + c1) / 2 * 1.5, z, z]
        a["LeftForeArm"] = [z, z, 40 * e * c1]
    elif kind == 1:  # squat bounce
        knee = 35 * e * (1 + c1) / 2
        for s in ("Left", "Right"):
            a[f"{s}UpLeg"] = [z, -knee, z]
            a[f"{s}Leg"] = [z, 2 * knee, z]
            a[f"{s}Foot"] = [z, -knee, z]
        root[:, 1] = -0.35 * (95 - 95 * np.cos(np.radians(knee)))
        a["LeftForeArm"] = [z, z, -50 * e + z]
        a["RightForeArm"] = [z, z, 50 * e + z]
    elif kind == 2:  # side step
        root[:, 0] = side * 18 * e * c2
        a["Spine"] = [6 * e * c2 * side, z, z]
        a["LeftArm"] = [-arm_down + 20 * e * c2, z, z]
        a["RightArm"] = [arm_down + 20 * e * c2, z, z]
    elif kind == 3:  # arm pump
        a["LeftArm"] = [-20 + z, -70 * e * (1 + c1) / 2, z]
        a["RightArm"] = [20 + z, -70 * e * (1 - c1) / 2, z]
        a["LeftForeArm"] = [z, z, -60 * e + z]
        a["RightForeArm"] = [z, z, 60 * e + z]
    elif kind == 4:  # twist
        a["Spine"] = [z, z, 30 * e * c2]
        a["Chest"] = [z, z, 20 * e * c2]
        a["Hips"] = [z, z, -10 * e * c2]
    elif kind == 5:  # kick on alternate beats
        leg = "LeftUpLeg" if side > 0 else "RightUpLeg"
        lift = 60 * e * np.maximum(c2, 0) ** 2
        a[leg] = [z, -lift, z]
        a[leg.replace("UpLeg", "Leg")] = [z, 0.5 * lift, z]
        a["LeftArm"] = [-arm_down + 30 * e * np.maximum(c2, 0), z, z]
    elif kind == 6:  # clap overhead
        up = (1 + c1) / 2
        a["LeftArm"] = [-arm_down + 150 * e * up, -10 * up, z]
        a["RightArm"] = [arm_down - 150 * e * up, -10 * up, z]
    elif kind == 7:  # march
        for s, sg in (("Left", 1), ("Right", -1)):
            lift = 45 * e * np.maximum(sg * c2, 0)
            a[f"{s}UpLeg"] = [z, -lift, z]
            a[f"{s}Leg"] = [z, lift, z]
            a[f"{s}Arm"] = [-sg * arm_down + z, 30 * e * sg * c2, z]
    elif kind == 8:  # arm circles
        a["LeftArm"] = [-arm_down + 50 * e * (1 + c1), 40 * e * s1, z]
        a["RightArm"] = [arm_down - 50 * e * (1 + c1), -40 * e * s1, z]
    elif kind == 9:  # jump
        h = np.maximum(c1, 0) ** 3
        root[:, 1] = 14 * e * h
        for s in ("Left", "Right"):
            a[f"{s}Leg"] = [z, 20 * e * (1 - h), z]
            a[f"{s}UpLeg"] = [z, -10 * e * (1 - h), z]
        a["LeftArm"] = [-arm_down + 120 * e * h, z, z]
        a["RightArm"] = [arm_down - 120 * e * h, z, z]
    elif kind == 10:  # sway
        a["Hips"] = [8 * e * c2, z, z]
        a["Spine"] = [-10 * e * c2, z, z]
        a["Neck"] = [6 * e * c2, z, z]
        a["LeftArm"] = [-arm_down + 25 * e * (1 + c2), z, z]
        a["RightArm"] = [arm_down - 25 * e * (1 - c2), z, z]
    else:  # disco point: one arm up and down diagonally
        arm = "LeftArm" if side > 0 else "RightArm"
        sg = 1 if side > 0 else -1
        a[arm] = [sg * (-arm_down + 130 * e * (1 + c2) / 2), -30 * e * (1 + c2) / 2, z]
        a["Hips"] = [z, z, 15 * e * c2 * sg]
    return a, root


def _dance_motion(bpm: float, moves: list[tuple[int, float]], energy: np.ndarray) -> Motion:
    """A dance: bar k plays moves[k] = (kind, side) with energy[k] (0..1), at ``bpm``."""
    sk = demo_skeleton()
    bar = 60.0 / bpm * BEATS_PER_BAR
    n = int(np.floor(len(moves) * bar * FPS))
    t = np.arange(n) / FPS
    k = np.minimum((t // bar).astype(int), len(moves) - 1)
    beat = (t / (60.0 / bpm)) % BEATS_PER_BAR
    # energy glides between bars over a quarter of a bar so there are no jumps
    e = np.interp(t, (np.arange(len(moves)) + 0.5) * bar, energy)
    angles = np.zeros((n, sk.n_joints, 3))
    root = np.zeros((n, 3))
    for kind in {m for m, _ in moves}:
        for side in (-1.0, 1.0):
            sel = np.array([moves[i] == (kind, side) for i in k])
            if not sel.any():
                continue
            # cross-fade each bar's move in and out over a beat to keep the dance smooth
            a, r = _move(kind, beat, e, side)
            w = np.zeros(n)
            w[sel] = 1.0
            w = np.convolve(w, np.ones(int(FPS * 0.4)) / int(FPS * 0.4), mode="same")
            for j, (zr, xr, yr) in a.items():
                angles[:, sk.index(j)] += w[:, None] * np.stack([zr, xr, yr], axis=1)
            root += w[:, None] * r
    rotations = Rotation.from_euler("ZXY", angles.reshape(-1, 3), degrees=True).as_quat().reshape(n, -1, 4)
    translations = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    translations[:, 0] = np.array([0.0, 95.0, 0.0]) + root
    return Motion(sk, FPS, rotations, translations)


def synth_music(bpm: float, energy: np.ndarray, seed: int, sr: int = SR) -> np.ndarray:
    """Drum-and-bass music [n], one bar per entry of ``energy`` (0..1), at ``bpm``."""
    rng = np.random.default_rng(seed)
    beat = 60.0 / bpm
    n = int(len(energy) * BEATS_PER_BAR * beat * sr)
    y = np.zeros(n)
    t_hit = np.arange(int(0.25 * sr)) / sr
    kick = np.sin(2 * np.pi * (50 + 90 * np.exp(-t_hit * 30)) * t_hit) * np.exp(-t_hit * 12)
    snare = rng.standard_normal(len(t_hit)) * np.exp(-t_hit * 25)
    hat = rng.standard_normal(len(t_hit)) * np.exp(-t_hit * 120)
    hat = np.diff(hat, prepend=0)
    roots = 55.0 * 2 ** (rng.choice([0, 3, 5, 7, 10], size=len(energy)) / 12)
    for i in range(len(energy) * BEATS_PER_BAR * 2):  # eighth notes
        start = int(i * beat / 2 * sr)
        e = energy[min(i // (2 * BEATS_PER_BAR), len(energy) - 1)]
        seg = slice(start, min(start + len(t_hit), n))
        m = seg.stop - seg.start
        pos = (i // 2) % BEATS_PER_BAR
        if i % 2 == 0:
            y[seg] += (1.0 if pos == 0 else 0.6 if pos == 2 else 0.15) * (0.4 + 0.6 * e) * kick[:m]
            if pos in (1, 3):
                y[seg] += 0.35 * (0.3 + 0.7 * e) * snare[:m]
        y[seg] += 0.12 * e * hat[:m]
    t = np.arange(n) / sr
    bar_of = np.minimum((t / (beat * BEATS_PER_BAR)).astype(int), len(energy) - 1)
    bass = np.sin(2 * np.pi * roots[bar_of] * t) * (0.5 + 0.5 * np.cos(2 * np.pi * t / beat))
    y += 0.15 * (0.2 + 0.8 * energy[bar_of]) * bass
    return (0.8 * y / np.abs(y).max()).astype(np.float32)


def _sections(n_bars: int, rng: np.random.Generator) -> np.ndarray:
    levels = []
    while len(levels) < n_bars:
        levels += [float(rng.choice([0.25, 0.5, 0.8, 1.0]))] * 4
    return np.array(levels[:n_bars])


DANCE_TEMPI = (92, 100, 108, 116, 120, 126, 132, 140)
BARS_PER_DANCE = 22


def demo_library_folder() -> Path:
    """The demo library folder (BVH + WAV + JSON per dance), generated on first use."""
    folder = cache_dir() / DEMO_VERSION / "library"
    done = folder / ".complete"
    if done.is_file():
        return folder
    write_dances(folder, DANCE_TEMPI)
    done.write_text(DEMO_VERSION)
    return folder


def write_dances(folder: Path, tempi, music: bool = True) -> None:
    """Demo-style dances into ``folder``: one per tempo (BVH and JSON, and WAV with ``music``),
    each a random sequence of the twelve moves whose energy follows its sections."""
    import soundfile as sf
    folder.mkdir(parents=True, exist_ok=True)
    for d, bpm in enumerate(tempi):
        rng = np.random.default_rng(100 + d)
        energy = _sections(BARS_PER_DANCE, rng)
        moves = [(int(rng.integers(12)), float(rng.choice([-1.0, 1.0]))) for _ in range(BARS_PER_DANCE)]
        name = f"demo_{d:02d}_{bpm}bpm"
        write_bvh(folder / f"{name}.bvh", _dance_motion(bpm, moves, energy))
        if music:
            sf.write(str(folder / f"{name}.wav"), synth_music(bpm, energy, seed=d), SR)
        (folder / f"{name}.json").write_text(json.dumps({"beats_per_bar": 4, "bpm": bpm, "tags": {"demo": "yes"}}))


def demo_song() -> Path:
    """The demo song: 118 bpm, 32 bars of quiet and loud sections (about 65 s)."""
    import soundfile as sf
    path = cache_dir() / DEMO_VERSION / "demo_song.wav"
    if not path.is_file():
        energy = np.array([0.2] * 4 + [0.5] * 8 + [1.0] * 8 + [0.3] * 4 + [1.0] * 8)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.wav")
        sf.write(str(tmp), synth_music(118.0, energy, seed=999), SR)
        tmp.replace(path)
    return path


def demo_library_path(progress=None) -> Path:
    """The demo library file, imported from the demo folder on first use."""
    from core.library import build_library, save_library
    path = cache_dir() / DEMO_VERSION / "demo.choreolib"
    if not path.is_file():
        save_library(path, build_library(demo_library_folder(), progress=progress))
    return path
