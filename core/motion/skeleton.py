"""The two motion records: a Skeleton (hierarchy and rest offsets) and a Motion on it."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass
class Skeleton:
    """A joint hierarchy.

    Parameters
    ----------
    names : list of str, length J
    parents : int array [J], parent index, -1 for the root; parents precede children.
    offsets : float array [J, 3], rest translation of each joint in its parent's frame.
    channels : list of tuple of str, the BVH channels of each joint in file order.
    end_sites : dict joint index -> offset [3] of its End Site (used for drawing).
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def rotation_order(self, j: int) -> str:
        """Intrinsic Euler order of joint j as scipy spells it ('ZXY'); 'ZXY' when it has none."""
        axes = "".join(c[0].upper() for c in self.channels[j] if c.lower().endswith("rotation"))
        return axes if len(axes) == 3 else "ZXY"

    def has_position_channels(self, j: int) -> bool:
        return any(c.lower().endswith("position") for c in self.channels[j])

    def same_hierarchy(self, other: "Skeleton") -> str | None:
        """None when both have the same joints, parents and channel layout, else the first difference."""
        if self.n_joints != other.n_joints:
            return f"{self.n_joints} joints against {other.n_joints}"
        for j in range(self.n_joints):
            if self.names[j] != other.names[j]:
                return f"joint {j} is '{self.names[j]}' against '{other.names[j]}'"
            if self.parents[j] != other.parents[j]:
                return f"joint '{self.names[j]}' has another parent"
            if tuple(self.channels[j]) != tuple(other.channels[j]):
                return (f"joint '{self.names[j]}' has channels {' '.join(self.channels[j])} "
                        f"against {' '.join(other.channels[j])}")
        return None

    def scale(self) -> float:
        """A length that sets the skeleton's units: the sum of its bone lengths along the longest chain."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        depth = np.zeros(self.n_joints)
        for j in range(1, self.n_joints):
            p = self.parents[j]
            depth[j] = (depth[p] if p >= 0 else 0.0) + lengths[j]
        return float(max(depth.max(), 1e-9))


@dataclass
class Motion:
    """A motion on a skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float, frames per second
    rotations : float array [T, J, 4], local joint rotations as scipy quaternions (x, y, z, w)
    translations : float array [T, J, 3], local joint translations; row 0 of each
        frame is the root position, the others equal the skeleton's offsets unless
        the file animates them.
    """

    skeleton: Skeleton
    fps: float
    rotations: np.ndarray
    translations: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    @property
    def root_pos(self) -> np.ndarray:
        return self.translations[:, 0]

    def frames(self, start: int, stop: int, step: int = 1) -> "Motion":
        return replace(self, rotations=self.rotations[start:stop:step], translations=self.translations[start:stop:step])
