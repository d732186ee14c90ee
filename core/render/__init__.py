"""Drawing dances with moderngl; no Qt here, so the viewport and video export share it."""
from .renderer import Camera, DanceRenderer, bone_pairs, contact_flags, frame_camera, look_at, perspective

__all__ = ["Camera", "DanceRenderer", "bone_pairs", "contact_flags", "frame_camera", "look_at", "perspective"]
