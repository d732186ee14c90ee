"""Files out: BVH lives in core.motion.bvh; video here."""
