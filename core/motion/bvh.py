"""Reading and writing BVH files.

The reader accepts any channel order per joint, position channels on any joint,
End Sites, tabs or spaces, blank lines, LF, CRLF or CR line ends, a UTF-8
byte-order mark and scientific notation. It refuses, naming the line, whatever
would import as wrong data: a row with more or fewer values than the HIERARCHY
declares, more or fewer rows than ``Frames``, non-finite or absurd values, a
frame time outside 0.1 ms .. 10 s, repeated axes, duplicate joint names, and a
HIERARCHY whose blocks do not nest. The writer produces the form most
tools read: the root with six channels, every other joint with three rotation
channels, constant translations folded into the OFFSET.
"""
from __future__ import annotations

import io
import logging
import os
import re
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import BVHError
from ..fileio import atomic_write_text
from .skeleton import Motion, Skeleton

log = logging.getLogger("choreo")
_AXES = {"x": 0, "y": 1, "z": 2}
_CHANNEL_RE = re.compile(r"^[XYZ](position|rotation)$", re.IGNORECASE)


MAX_OFFSET = 1e6         # skeleton units: larger offsets or positions are not a body
MAX_ROTATION = 1e5       # degrees: larger angles are corrupt data, not many turns
FRAME_TIME_RANGE = (1e-4, 10.0)


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a Motion; raises BVHError naming the file, the line and the problem.

    A Z-up file (the head above the pelvis along Z, below it along Y) is turned
    to Y-up, and the ``choreo`` logger says so.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise BVHError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise BVHError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    try:
        motion = parse_bvh(text)
    except BVHError as exc:
        raise BVHError(f"{path}: {exc}") from None
    from .kinematics import to_y_up
    motion, turned = to_y_up(motion)
    if turned:
        log.warning("%s: the skeleton stands along Z; turned to Y-up", path)
    return motion


def parse_bvh(text: str) -> Motion:
    """Parse the text of a BVH file (lines end in LF, CRLF or CR; a BOM is dropped)."""
    lines = text.lstrip("\ufeff").splitlines()
    motion_at = next((i for i, line in enumerate(lines) if line.split()[:1] == ["MOTION"]), None)
    if motion_at is None:
        raise BVHError("no MOTION section")
    skeleton = _parse_hierarchy([(tok, i + 1) for i, line in enumerate(lines[:motion_at]) for tok in line.split()])
    n_frames, frame_time, data_at = _parse_motion_header(lines, motion_at)
    data = _parse_frames(lines, data_at, n_frames, skeleton)
    rotations, translations = _channels_to_local(skeleton, data)
    return Motion(skeleton, 1.0 / frame_time, rotations, translations)


def _parse_hierarchy(tokens: list[tuple[str, int]]) -> Skeleton:
    """The skeleton from (word, line number) pairs of the HIERARCHY section."""
    if not tokens or tokens[0][0] != "HIERARCHY":
        raise BVHError(f"line {tokens[0][1] if tokens else 1}: does not start with HIERARCHY")
    names: list[str] = []
    parents, offsets, channels, end_sites = [], [], [], {}
    has_offset: list[bool] = []
    stack: list[int] = []      # open blocks: joint index, or -2 for an End Site
    expect_block = False       # a name or "End Site" was just read: "{" must follow
    pos = 1

    def take(n: int, what: str, line: int) -> list[str]:
        nonlocal pos
        words = [t for t, _ in tokens[pos:pos + n]]
        if len(words) < n:
            raise BVHError(f"line {line}: {what} ends early")
        pos += n
        return words

    while pos < len(tokens):
        tok, line = tokens[pos]
        pos += 1
        if expect_block and tok != "{":
            raise BVHError(f"line {line}: expected '{{' after the joint or End Site, found '{tok}'")
        if tok in ("ROOT", "JOINT"):
            if stack and stack[-1] == -2:
                raise BVHError(f"line {line}: {tok} inside an End Site")
            if tok == "ROOT" and (names or stack):
                raise BVHError(f"line {line}: a second ROOT")
            if tok == "JOINT" and not stack:
                raise BVHError(f"line {line}: JOINT outside the ROOT's braces")
            (name,) = take(1, tok, line)
            if name in names:
                raise BVHError(f"line {line}: joint name '{name}' is used twice")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            has_offset.append(False)
            channels.append(())
            expect_block = True
        elif tok == "End":
            if take(1, "End Site", line) != ["Site"]:
                raise BVHError(f"line {line}: 'End' must be followed by 'Site'")
            if not stack or stack[-1] == -2:
                raise BVHError(f"line {line}: End Site outside a joint")
            expect_block = True
        elif tok == "{":
            if not expect_block:
                raise BVHError(f"line {line}: '{{' without a joint or End Site before it")
            prev = tokens[pos - 2][0]
            stack.append(-2 if prev == "Site" else len(names) - 1)
            expect_block = False
        elif tok == "}":
            if not stack:
                raise BVHError(f"line {line}: unbalanced '}}'")
            j = stack.pop()
            if j >= 0 and not has_offset[j]:
                raise BVHError(f"line {line}: joint '{names[j]}' has no OFFSET")
        elif tok == "OFFSET":
            if not stack:
                raise BVHError(f"line {line}: OFFSET before any joint")
            values = _numbers(take(3, "OFFSET", line), line, "OFFSET", MAX_OFFSET)
            if stack[-1] == -2:
                end_sites[stack[-2]] = np.array(values)
            else:
                if has_offset[stack[-1]]:
                    raise BVHError(f"line {line}: joint '{names[stack[-1]]}' has a second OFFSET")
                offsets[stack[-1]], has_offset[stack[-1]] = values, True
        elif tok == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise BVHError(f"line {line}: CHANNELS {'inside an End Site' if stack else 'before any joint'}")
            j = stack[-1]
            if channels[j]:
                raise BVHError(f"line {line}: joint '{names[j]}' has a second CHANNELS")
            (count,) = take(1, "CHANNELS", line)
            if not count.isdigit() or not 1 <= int(count) <= 6:
                raise BVHError(f"line {line}: CHANNELS of joint '{names[j]}' needs a count 1-6, not '{count}'")
            chans = tuple(take(int(count), "CHANNELS", line))
            bad = [c for c in chans if not _CHANNEL_RE.match(c)]
            if bad:
                raise BVHError(f"line {line}: joint '{names[j]}' has an unknown channel '{bad[0]}'")
            for kind in ("rotation", "position"):
                axes = [c[0].upper() for c in chans if c.lower().endswith(kind)]
                if len(set(axes)) != len(axes):
                    raise BVHError(f"line {line}: joint '{names[j]}' repeats a {kind} axis in {' '.join(chans)}")
            channels[j] = chans
        else:
            raise BVHError(f"line {line}: unexpected word '{tok}' in HIERARCHY")
    if expect_block or stack:
        raise BVHError(f"line {tokens[-1][1]}: HIERARCHY ends inside an open block (a '}}' is missing)")
    if not names:
        raise BVHError("no joints in HIERARCHY")
    return Skeleton(names, np.array(parents, dtype=int), np.array(offsets, dtype=float), list(channels), end_sites)


def _numbers(words: list[str], line: int, what: str, limit: float) -> list[float]:
    try:
        values = [float(w) for w in words]
    except ValueError:
        raise BVHError(f"line {line}: {what} needs numbers, found '{' '.join(words)}'") from None
    if not all(np.isfinite(values)) or max(abs(v) for v in values) > limit:
        raise BVHError(f"line {line}: {what} value out of range ({' '.join(words)})")
    return values


def _parse_motion_header(lines: list[str], motion_at: int) -> tuple[int, float, int]:
    """(frames, frame time, index of the first data line) after the MOTION line."""
    rest = [(i, line.strip()) for i, line in enumerate(lines[motion_at + 1:], motion_at + 1) if line.strip()]
    if len(rest) < 2:
        raise BVHError(f"line {motion_at + 1}: MOTION lacks 'Frames:' and 'Frame Time:'")
    (i_frames, frames_line), (i_time, time_line) = rest[0], rest[1]
    m = re.fullmatch(r"Frames:\s*(\S+)", frames_line)
    if not m or not m.group(1).isdigit() or int(m.group(1)) < 1:
        raise BVHError(f"line {i_frames + 1}: expected 'Frames: N' with N >= 1, found '{frames_line[:40]}'")
    t = re.fullmatch(r"Frame\s+Time:\s*(\S+)", time_line)
    try:
        frame_time = float(t.group(1)) if t else float("nan")
    except ValueError:
        frame_time = float("nan")
    lo, hi = FRAME_TIME_RANGE
    if not lo <= frame_time <= hi:
        raise BVHError(f"line {i_time + 1}: expected 'Frame Time: T' with {lo:g} <= T <= {hi:g} s, "
                       f"found '{time_line[:40]}'")
    return int(m.group(1)), frame_time, i_time + 1


def _parse_frames(lines: list[str], start: int, n_frames: int, skeleton: Skeleton) -> np.ndarray:
    """[n_frames, C] values, checked row by row against the header."""
    rows = [(i + 1, line) for i, line in enumerate(lines[start:], start) if line.strip()]
    n_channels = sum(len(c) for c in skeleton.channels)
    if len(rows) != n_frames:
        where = f"line {rows[n_frames][0]}: " if len(rows) > n_frames else ""
        raise BVHError(f"{where}'Frames: {n_frames}' but the file holds {len(rows)} frame rows")
    try:
        data = np.loadtxt([r for _, r in rows], dtype=float, ndmin=2)
    except ValueError:
        data = None
    if data is None or data.shape != (n_frames, n_channels):
        # the fast path failed: find the first row that is wrong, to name it
        for line, row in rows:
            words = row.split()
            if len(words) != n_channels:
                raise BVHError(f"line {line}: {len(words)} values, but the HIERARCHY declares {n_channels} channels")
            _numbers(words, line, "frame data", np.inf)
        data = np.array([r.split() for _, r in rows], dtype=float)
    rotation = np.array([c.lower().endswith("rotation") for chans in skeleton.channels for c in chans])
    bad = ~np.isfinite(data) | (np.abs(data) > np.where(rotation, MAX_ROTATION, MAX_OFFSET))
    if bad.any():
        r, c = np.argwhere(bad)[0]
        name = [f"{skeleton.names[j]} {ch}" for j, chans in enumerate(skeleton.channels) for ch in chans][c]
        raise BVHError(f"line {rows[r][0]}: {name} = {data[r, c]} is {'not finite' if not np.isfinite(data[r, c]) else 'out of range'}")
    return data


def _channels_to_local(skeleton: Skeleton, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame data [T, C] -> local rotations [T, J, 4] and translations [T, J, 3]."""
    T, J = data.shape[0], skeleton.n_joints
    rotations = np.zeros((T, J, 4))
    rotations[..., 3] = 1.0
    translations = np.broadcast_to(skeleton.offsets, (T, J, 3)).copy()
    col = 0
    for j, chans in enumerate(skeleton.channels):
        cols = np.arange(col, col + len(chans))
        col += len(chans)
        rot = [(c[0].upper(), k) for c, k in zip(chans, cols) if c.lower().endswith("rotation")]
        for c, k in zip(chans, cols):
            if c.lower().endswith("position"):
                translations[:, j, _AXES[c[0].lower()]] = data[:, k]
        if rot:
            order = "".join(a for a, _ in rot)
            rotations[:, j] = Rotation.from_euler(order, data[:, [k for _, k in rot]], degrees=True).as_quat()
    return rotations, translations


def write_bvh(path: str | os.PathLike, motion: Motion, tolerance: float = 1e-5) -> list[str]:
    """Write a Motion as BVH, atomically.

    The root gets six channels and every other joint three rotation channels in
    its own Euler order. A non-root joint whose translation is constant (within
    ``tolerance`` times the skeleton's scale) has it folded into its OFFSET; one
    whose translation moves keeps position channels so no motion is lost.

    Returns
    -------
    notes : list of str, one per joint that kept position channels.
    """
    sk = motion.skeleton
    scale = sk.scale()
    mean_t = motion.translations.mean(axis=0)
    moving = np.abs(motion.translations - mean_t).max(axis=0).max(axis=1) > tolerance * scale
    moving[0] = True
    notes = [f"joint '{sk.names[j]}' has moving translation; kept as position channels"
             for j in np.flatnonzero(moving[1:]) + 1]

    lines = ["HIERARCHY"]
    columns = []
    depth = [0] * sk.n_joints
    order = [sk.rotation_order(j) for j in range(sk.n_joints)]

    def close_to(d_target: int, current: int) -> int:
        while current > d_target:
            current -= 1
            lines.append("  " * current + "}")
        return current

    open_depth = 0
    for j in range(sk.n_joints):
        p = sk.parents[j]
        depth[j] = 0 if p < 0 else depth[p] + 1
        open_depth = close_to(depth[j], open_depth)
        ind = "  " * depth[j]
        lines.append(f"{ind}{'ROOT' if p < 0 else 'JOINT'} {sk.names[j]}")
        lines.append(f"{ind}{{")
        offset = np.zeros(3) if p < 0 else (sk.offsets[j] if moving[j] else mean_t[j])
        lines.append(f"{ind}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        rot_names = [f"{a}rotation" for a in order[j]]
        pos_names = ["Xposition", "Yposition", "Zposition"] if moving[j] else []
        lines.append(f"{ind}  CHANNELS {len(pos_names) + 3} {' '.join(pos_names + rot_names)}")
        columns.append((j, bool(moving[j])))
        open_depth = depth[j] + 1
        if not sk.children(j):
            end = sk.end_sites.get(j, np.zeros(3))
            lines += [f"{ind}  End Site", f"{ind}  {{",
                      f"{ind}    OFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}", f"{ind}  }}"]
    close_to(0, open_depth)

    blocks = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock: the angles still give the same rotation
        for j, has_pos in columns:
            if has_pos:
                blocks.append(motion.translations[:, j])
            blocks.append(Rotation.from_quat(motion.rotations[:, j]).as_euler(order[j], degrees=True))
    data = np.concatenate(blocks, axis=1)
    buf = io.StringIO()
    buf.write("\n".join(lines) + "\n")
    buf.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {1.0 / motion.fps:.7f}\n")
    np.savetxt(buf, data, fmt="%.6f")
    atomic_write_text(path, buf.getvalue())
    return notes
