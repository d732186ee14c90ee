"""A plan: which source frames of which dance go to which span of the song.

Every generation method returns a ``Plan``; ``core.stitch`` turns it into one
continuous dance. A plan does not assume one segment per bar: each
``Placement`` maps a target span of the song [start, end) (seconds) onto a
source span of one library dance [source_start, source_end) (seconds of that
dance's motion) through a time warp:

- ``{"kind": "uniform"}``: a uniform stretch, target start -> source start,
  target end -> source end;
- ``{"kind": "beats", "target": [s, ...], "source": [s, ...]}``: piecewise
  linear through the knots (e.g. the source's beats onto the song's), the first
  and last knots being the spans' ends.

``blend_in`` / ``blend_out`` are the seconds at the start / end of a placement
that the join policy may correct to meet its neighbour (the cubic
inertialisation corrects one side of each seam: the unpinned one). Placements
are in song order and tile the danced part of the song without gaps or
overlaps. ``cost`` holds the method's own cost terms.

JSON (``Plan.to_json``)::

    {"method": NAME, "parameters": {...}, "total_cost": x or null (a method that minimises none),
     "placements": [{"start", "end", "dance", "mirrored", "source_start",
                     "source_end", "warp", "blend_in", "blend_out",
                     "segment": ID or null, "pinned", "cost": {...}}, ...],
     "bars": [...]}       # bar-based methods only, one entry per bar

``bars`` repeats the placements in the shape of version 1 (``index``,
``start``, ``end``, ``segment``, ``pinned``, ``stretch_factor``, ``cost``), so
older readers of plan files keep working.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .errors import ChoreoError

# seconds: placements closer than this are contiguous (times are stored as floats)
TIME_TOLERANCE = 1e-6


class PlanError(ChoreoError):
    """A plan that is malformed or does not fit the library."""


@dataclass(frozen=True)
class Pin:
    """A span of the song [start, end) seconds that must be danced by ``segment`` (a library id)."""

    start: float
    end: float
    segment: str


JOINS = ("inertialise", "slerp", "slerp-hold")  # how a placement joins the one before (core.stitch)


@dataclass(frozen=True)
class Placement:
    start: float
    end: float
    dance: str
    mirrored: bool
    source_start: float
    source_end: float
    warp: dict = field(default_factory=lambda: {"kind": "uniform"})
    blend_in: float = 0.0
    blend_out: float = 0.0
    segment: str | None = None
    pinned: bool = False
    cost: dict = field(default_factory=dict)
    join: str = "inertialise"  # how it joins the placement before: see core.stitch

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def stretch_factor(self) -> float:
        """Target seconds per source second (2 = played at half speed)."""
        return self.duration / (self.source_end - self.source_start)

    def source_times(self, times: np.ndarray) -> np.ndarray:
        """Source seconds [n] of the dance at song seconds ``times`` [n]; outside the span the
        first or last stretch of the warp goes on (the motion before or after it, played alike)."""
        times = np.asarray(times, float)
        if self.warp.get("kind") != "beats":
            u = (times - self.start) / self.duration
            return self.source_start + u * (self.source_end - self.source_start)
        t, s = np.asarray(self.warp["target"], float), np.asarray(self.warp["source"], float)
        inside = np.interp(times, t, s)
        before = s[0] + (times - t[0]) * (s[1] - s[0]) / (t[1] - t[0])
        after = s[-1] + (times - t[-1]) * (s[-1] - s[-2]) / (t[-1] - t[-2])
        return np.where(times < t[0], before, np.where(times > t[-1], after, inside))

    def to_json(self) -> dict:
        d = asdict(self)
        d["cost"] = {k: float(v) for k, v in self.cost.items()}
        return d

    @classmethod
    def from_json(cls, d: dict, where: str = "placement") -> "Placement":
        if not isinstance(d, dict):
            raise PlanError(f"{where}: must be an object")
        try:
            p = cls(start=_number(d, "start", where), end=_number(d, "end", where), dance=str(d["dance"]),
                    mirrored=bool(d.get("mirrored", False)),
                    source_start=_number(d, "source_start", where), source_end=_number(d, "source_end", where),
                    warp=dict(d.get("warp") or {"kind": "uniform"}),
                    blend_in=_number(d, "blend_in", where, 0.0), blend_out=_number(d, "blend_out", where, 0.0),
                    segment=None if d.get("segment") is None else str(d["segment"]),
                    pinned=bool(d.get("pinned", False)),
                    cost={str(k): float(v) for k, v in (d.get("cost") or {}).items()},
                    join=str(d.get("join", "inertialise")))
        except KeyError as exc:
            raise PlanError(f"{where}: field {exc} is missing") from None
        except (TypeError, ValueError) as exc:
            raise PlanError(f"{where}: {exc}") from None
        p.check(where)
        return p

    def check(self, where: str = "placement") -> None:
        """PlanError naming the field when the placement is not self-consistent."""
        if not self.end > self.start:
            raise PlanError(f"{where}: end {self.end} is not after start {self.start}")
        if not self.source_end > self.source_start:
            raise PlanError(f"{where}: source_end {self.source_end} is not after source_start {self.source_start}")
        if self.source_start < -TIME_TOLERANCE:
            raise PlanError(f"{where}: source_start {self.source_start} is negative")
        if self.blend_in < 0 or self.blend_out < 0 or self.blend_in + self.blend_out > self.duration + TIME_TOLERANCE:
            raise PlanError(f"{where}: blend_in {self.blend_in} and blend_out {self.blend_out} "
                            f"do not fit its {self.duration:.3f} s")
        if self.join not in JOINS:
            raise PlanError(f"{where}: join {self.join!r} is not one of {', '.join(JOINS)}")
        kind = self.warp.get("kind")
        if kind == "beats":
            target, source = self.warp.get("target"), self.warp.get("source")
            if not isinstance(target, list) or not isinstance(source, list) or len(target) != len(source) \
                    or len(target) < 2:
                raise PlanError(f"{where}: warp 'beats' needs equally long 'target' and 'source' knot lists")
            t, s = np.asarray(target, float), np.asarray(source, float)
            if np.any(np.diff(t) <= 0) or np.any(np.diff(s) <= 0):
                raise PlanError(f"{where}: warp knots must increase")
            if abs(t[0] - self.start) > 1e-4 or abs(t[-1] - self.end) > 1e-4 \
                    or abs(s[0] - self.source_start) > 1e-4 or abs(s[-1] - self.source_end) > 1e-4:
                raise PlanError(f"{where}: warp knots must start and end at the spans' ends")
        elif kind != "uniform":
            raise PlanError(f"{where}: warp kind {kind!r} is not 'uniform' or 'beats'")


def _number(d: dict, key: str, where: str, default: float | None = None) -> float:
    if key not in d:
        if default is None:
            raise PlanError(f"{where}: field '{key}' is missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PlanError(f"{where}: field '{key}' must be a finite number, not {v!r}")
    return float(v)


@dataclass(frozen=True)
class Plan:
    """A method's dance for a song: placements in song order, tiling the danced span."""

    method: str
    parameters: dict
    placements: list[Placement]
    total_cost: float | None  # None: the method minimises no cost
    bar_based: bool = False

    def __post_init__(self) -> None:
        for i, p in enumerate(self.placements):
            p.check(f"placement {i}")
        for i in range(1, len(self.placements)):
            a, b = self.placements[i - 1], self.placements[i]
            if abs(b.start - a.end) > TIME_TOLERANCE:
                what = "a gap" if b.start > a.end else "an overlap"
                raise PlanError(f"placement {i}: {what} of {abs(b.start - a.end):.6f} s after placement {i - 1}")

    @property
    def start(self) -> float:
        return self.placements[0].start

    @property
    def end(self) -> float:
        return self.placements[-1].end

    @property
    def segment_ids(self) -> list[str | None]:
        return [p.segment for p in self.placements]

    def segment_usage(self) -> dict[str, int]:
        """How many placements play each library segment, most used first."""
        counts: dict[str, int] = {}
        for p in self.placements:
            if p.segment is not None:
                counts[p.segment] = counts.get(p.segment, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))

    def index_at(self, t: float) -> int:
        """The index of the placement that dances song time ``t`` (clamped to the plan)."""
        starts = np.array([p.start for p in self.placements])
        return int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1))

    def with_blends(self, transition: float) -> "Plan":
        """The plan with the default join windows: each seam is corrected over ``transition``
        seconds on one side, the later placement's start, unless only it is pinned: then the
        earlier placement's end, so a pinned span keeps its own motion."""
        out = [replace(p, blend_in=0.0, blend_out=0.0) for p in self.placements]
        for i in range(1, len(out)):
            a, b = out[i - 1], out[i]
            if b.pinned and not a.pinned:
                out[i - 1] = replace(a, blend_out=min(transition, a.duration - a.blend_in))
            else:
                out[i] = replace(b, blend_in=min(transition, b.duration))
        return replace(self, placements=out)

    def with_every_seam_joined(self, transition: float) -> "Plan":
        """The plan with a correction window of ``transition`` seconds wherever a seam's own windows
        are shorter together (a cross-fade of a few milliseconds is a cut): placed as
        ``with_blends`` places them, joined by inertialisation; longer windows are kept."""
        out = list(self.placements)
        for i in range(1, len(out)):
            a, b = out[i - 1], out[i]
            if a.blend_out + b.blend_in >= transition - TIME_TOLERANCE:
                continue
            if b.pinned and not a.pinned:
                out[i - 1] = replace(a, blend_out=min(transition, a.duration - a.blend_in))
                out[i] = replace(b, blend_in=0.0, join="inertialise")
            else:
                out[i] = replace(b, blend_in=min(transition, b.duration - b.blend_out), join="inertialise")
        return replace(self, placements=out)

    def to_json(self) -> dict:
        data = {"method": self.method, "parameters": dict(self.parameters), "total_cost": None if self.total_cost is None else float(self.total_cost),
                "placements": [p.to_json() for p in self.placements], "segment_usage": self.segment_usage()}
        if self.bar_based:
            data["bars"] = [{"index": q, "start": p.start, "end": p.end, "segment": p.segment, "pinned": p.pinned,
                             "stretch_factor": p.stretch_factor, "cost": {k: float(v) for k, v in p.cost.items()}}
                            for q, p in enumerate(self.placements)]
        return data

    @classmethod
    def from_json(cls, data: dict, where: str = "plan") -> "Plan":
        """A plan from ``to_json``'s form; PlanError naming the placement and field otherwise."""
        if not isinstance(data, dict) or not isinstance(data.get("placements"), list) or not data["placements"]:
            raise PlanError(f"{where}: needs a non-empty 'placements' list")
        placements = [Placement.from_json(p, f"{where}: placement {i}") for i, p in enumerate(data["placements"])]
        try:
            return cls(str(data.get("method", "authoring")), dict(data.get("parameters") or {}), placements,
                       None if data.get("total_cost") is None else float(data["total_cost"]), "bars" in data)
        except PlanError as exc:
            raise PlanError(f"{where}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise PlanError(f"{where}: {exc}") from None


def cost_text(plan: Plan, digits: int = 3) -> str:
    """", total cost x" for a plan whose method minimises a cost, "" otherwise."""
    return "" if plan.total_cost is None else f", total cost {plan.total_cost:.{digits}f}"
