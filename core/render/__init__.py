"""Drawing dances with moderngl; no Qt here, so the viewport and video export share it."""
from .renderer import Camera, DanceRenderer, bone_pairs, look_at, perspective

__all__ = ["Camera", "DanceRenderer", "bone_pairs", "look_at", "perspective"]
