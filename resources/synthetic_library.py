"""Libraries of any size with the structure of real ones, for engine tests and benchmarks.

A real library is made of dances: each bar's last pose is one frame away from
the next bar's first, poses drift smoothly within a dance, and climax and
intensity follow the music's phrases. ``random_library`` draws such dances: per
link, a direction that turns smoothly at a random rate (a random walk on the
sphere), sampled at each bar's first and last frame; rates are the directions'
time derivatives. Only the features the engine reads are made (no skeleton, no
frames), so a library of 20,000 segments takes a second to draw.
"""
from __future__ import annotations

import numpy as np

from core.library import Library, Segment, SegmentFeatures

LINKS = 10
FPS = 30.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_library(n_segments: int, seed: int = 0, bars_per_dance: int = 40,
                   structured: bool = True) -> Library:
    """A library of ``n_segments`` one-bar segments in dances of ``bars_per_dance`` bars.

    structured=False draws every segment's join features independently (no
    dances, no continuations): the hardest case for a sparse transition graph.
    """
    rng = np.random.default_rng(seed)
    M = n_segments
    duration = rng.uniform(1.6, 2.4, M)
    dance = np.arange(M) // bars_per_dance
    bar = np.arange(M) % bars_per_dance
    if structured:
        # per dance a base pose per link, turning with a random-walk velocity
        steps = int(np.ceil(2.4 * FPS))
        direction = _unit(rng.standard_normal((M, LINKS, 3)) * 0.15 + np.array([0.0, -1.0, 0.0]))
        for d in range(dance.max() + 1):
            rows = np.flatnonzero(dance == d)
            walk = np.cumsum(rng.standard_normal((len(rows), LINKS, 3)) * 0.5, axis=0)
            direction[rows] = _unit(direction[rows[0]] + walk)
        velocity = rng.standard_normal((M, LINKS, 3)) * 0.6
        velocity -= (velocity * direction).sum(-1, keepdims=True) * direction  # tangent to the sphere
        entry_dir = direction
        exit_dir = _unit(direction + velocity * (steps - 1) / FPS)
        entry_rate, exit_rate = velocity, velocity + rng.standard_normal((M, LINKS, 3)) * 0.2
        # bar b + 1 starts one frame after bar b ends
        same = np.r_[dance[1:] == dance[:-1], False]
        nxt = np.flatnonzero(same)
        entry_dir[nxt + 1] = _unit(exit_dir[nxt] + exit_rate[nxt] / FPS)
        entry_rate[nxt + 1] = exit_rate[nxt]
        phrase = 0.5 + 0.4 * np.sin(bar / 4.0 + rng.uniform(0, 6.3, dance.max() + 1)[dance])
        climax = np.clip(phrase + rng.normal(0, 0.1, M), 0, 1)
    else:
        entry_dir, exit_dir = _unit(rng.standard_normal((M, LINKS, 3))), _unit(rng.standard_normal((M, LINKS, 3)))
        entry_rate, exit_rate = rng.standard_normal((M, LINKS, 3)), rng.standard_normal((M, LINKS, 3))
        climax = rng.random(M)
    f = SegmentFeatures(intensity=np.clip(climax + rng.normal(0, 0.1, M), 0, None), climax=climax,
                        rms=climax.copy(), duration=duration, entry_dir=entry_dir, entry_rate=entry_rate,
                        exit_dir=exit_dir, exit_rate=exit_rate, shape=rng.standard_normal((M, 240)),
                        music=rng.standard_normal((M, 30)), motion=rng.standard_normal((M, 37)), sim_scale=480.0)
    segments = [Segment(f"d{dance[i]}:{bar[i]}", int(dance[i]), int(bar[i]), 0, 1, float(duration[i]))
                for i in range(M)]
    return Library(None, {}, FPS, [], segments, f)
