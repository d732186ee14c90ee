"""Skeletons, motions, BVH files, kinematics and motion features."""
from .skeleton import Motion, Skeleton

__all__ = ["Motion", "Skeleton"]
