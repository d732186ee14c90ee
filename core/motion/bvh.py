"""Reading and writing BVH files.

The reader accepts any channel order per joint, position channels on any joint,
End Sites, tabs or spaces and any frame time. The writer produces the form most
tools read: the root with six channels, every other joint with three rotation
channels, constant translations folded into the OFFSET.
"""
from __future__ import annotations

import io
import os
import re
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import BVHError
from ..fileio import atomic_write_text
from .skeleton import Motion, Skeleton

_AXES = {"x": 0, "y": 1, "z": 2}
_CHANNEL_RE = re.compile(r"^[XYZ](position|rotation)$", re.IGNORECASE)


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a Motion; raises BVHError naming the file and the problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise BVHError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    try:
        return parse_bvh(text)
    except BVHError as exc:
        raise BVHError(f"{path}: {exc}") from None


def parse_bvh(text: str) -> Motion:
    """Parse the text of a BVH file."""
    head, sep, body = text.partition("MOTION")
    if not sep:
        raise BVHError("no MOTION section")
    tokens = head.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise BVHError("does not start with HIERARCHY")
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack: list[int] = []
    pos = 1
    in_end_site = False

    def floats(n: int) -> list[float]:
        nonlocal pos
        try:
            values = [float(t) for t in tokens[pos:pos + n]]
        except ValueError:
            raise BVHError(f"expected {n} numbers after '{tokens[pos - 1]}'") from None
        if len(values) != n:
            raise BVHError("hierarchy ends early")
        pos += n
        return values

    while pos < len(tokens):
        tok = tokens[pos]
        pos += 1
        if tok in ("ROOT", "JOINT"):
            if pos >= len(tokens):
                raise BVHError(f"{tok} without a name")
            if tok == "ROOT" and names:
                raise BVHError("more than one ROOT")
            names.append(tokens[pos])
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            pos += 1
        elif tok == "End":
            pos += 1  # "Site"
            in_end_site = True
        elif tok == "{":
            if in_end_site:
                stack.append(-2)
            else:
                if not names:
                    raise BVHError("'{' before any joint")
                stack.append(len(names) - 1)
        elif tok == "}":
            if not stack:
                raise BVHError("unbalanced '}' in HIERARCHY")
            stack.pop()
            in_end_site = False
        elif tok == "OFFSET":
            values = floats(3)
            if in_end_site:
                end_sites[stack[-2] if len(stack) > 1 else len(names) - 1] = np.array(values)
            elif names:
                offsets[-1] = values
        elif tok == "CHANNELS":
            try:
                n = int(tokens[pos])
            except (ValueError, IndexError):
                raise BVHError(f"CHANNELS of joint '{names[-1]}' has no count") from None
            chans = tuple(tokens[pos + 1:pos + 1 + n])
            if len(chans) != n or not all(_CHANNEL_RE.match(c) for c in chans):
                raise BVHError(f"joint '{names[-1]}' has malformed CHANNELS {' '.join(chans)}")
            channels[-1] = chans
            pos += 1 + n
        else:
            raise BVHError(f"unexpected word '{tok}' in HIERARCHY")
    if stack:
        raise BVHError("unbalanced '{' in HIERARCHY")
    if not names:
        raise BVHError("no joints in HIERARCHY")

    skeleton = Skeleton(names, np.array(parents, dtype=int), np.array(offsets, dtype=float),
                        list(channels), end_sites)
    frames_m = re.search(r"Frames:\s*(\d+)", body)
    time_m = re.search(r"Frame\s+Time:\s*([-+0-9.eE]+)", body)
    if not frames_m or not time_m:
        raise BVHError("MOTION section lacks 'Frames:' or 'Frame Time:'")
    n_frames = int(frames_m.group(1))
    frame_time = float(time_m.group(1))
    if not frame_time > 0:
        raise BVHError(f"Frame Time {frame_time} is not positive")
    n_channels = sum(len(c) for c in channels)
    try:
        data = np.array(body[time_m.end():].split(), dtype=float)
    except ValueError:
        raise BVHError("frame data holds something that is not a number") from None
    if n_frames == 0 or data.size < n_frames * n_channels:
        raise BVHError(f"declares {n_frames} frames of {n_channels} channels "
                       f"but holds {data.size // max(n_channels, 1)} frames")
    data = data[:n_frames * n_channels].reshape(n_frames, n_channels)
    rotations, translations = _channels_to_local(skeleton, data)
    return Motion(skeleton, 1.0 / frame_time, rotations, translations)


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
