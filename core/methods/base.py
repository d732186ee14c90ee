"""The interface every generation method shares.

A method is a small object with explicit parameters (``Method.PARAMETERS``),
built from keyword arguments, with

- ``generate(request) -> Plan``: a whole dance for the song, every pin kept;
- ``step(request, previous, start, end) -> Placement``: the next placement for
  the song span [start, end) given the placement before it (None at the start),
  which live choreography calls as the music arrives;
- ``candidates(request, bar) -> (relevance [M], allowed [M])``: what the
  feedback search of one bar starts from.

A ``Request`` carries the song analysis, the library, the pins (spans of the
song, each danced by one library segment) and a segment filter (tags). Methods
fill the gaps between pins; one whose unit is not a bar cuts its units at the
pins. Each method may keep derived data between calls on the same request (the
authoring fill caches its cost matrices and solved runs).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..errors import ChoreoError
from ..fill import fits_stretch, stretch_factors
from ..library import Library
from ..music.analysis import SongAnalysis
from ..plan import Pin, Placement, Plan
from ..search import relevance
from ..stitch import TRANSITION


class MethodError(ChoreoError):
    """A method that is unknown, unavailable, or given a bad parameter."""


@dataclass(frozen=True)
class Parameter:
    """One parameter of a method: its default fixes its type."""

    name: str
    default: Any
    help: str
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None

    def check(self, value: Any, method: str) -> Any:
        """``value`` converted to the parameter's type and checked; MethodError naming it otherwise."""
        where = f"method {method}: parameter {self.name}"
        kind = type(self.default)
        try:
            if kind is bool:
                if isinstance(value, str):
                    if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                        raise ValueError(value)
                    value = value.lower() in ("true", "1", "yes")
                value = bool(value)
            elif kind is int:
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError(value)
                value = int(value)
            elif kind is float:
                value = float(value)
                if not np.isfinite(value):
                    raise ValueError(value)
            else:
                value = str(value)
        except (TypeError, ValueError):
            raise MethodError(f"{where}: {value!r} is not a {kind.__name__}") from None
        if self.choices is not None and value not in self.choices:
            raise MethodError(f"{where}: {value!r} is not one of {', '.join(map(str, self.choices))}")
        if self.low is not None and value < self.low or self.high is not None and value > self.high:
            raise MethodError(f"{where}: {value} is outside {self.low}..{self.high}")
        return value

    def to_json(self) -> dict:
        d = {"name": self.name, "default": self.default, "type": type(self.default).__name__, "help": self.help}
        if self.choices is not None:
            d["choices"] = list(self.choices)
        if self.low is not None or self.high is not None:
            d["range"] = [self.low, self.high]
        return d


@dataclass
class Request:
    """What a method is asked to dance.

    song : the analysed song on its (corrected) grid
    library : the motion library
    pins : spans of the song the user fixed, in song order, not overlapping
    allowed : [M] bool, the segments a method may choose for free spans (None: all)
    """

    song: SongAnalysis
    library: Library
    pins: list[Pin] = field(default_factory=list)
    allowed: np.ndarray | None = None

    @property
    def bars(self) -> np.ndarray:
        return self.song.grid.bars

    def allowed_mask(self) -> np.ndarray:
        return np.ones(len(self.library), bool) if self.allowed is None else np.asarray(self.allowed, bool)

    def pinned_bars(self) -> dict[int, int]:
        """bar index -> segment index for every pin (bar-based methods: each pin must cover one bar)."""
        bars = self.bars
        out = {}
        for pin in self.pins:
            q = int(np.argmin(np.abs(bars[:, 0] - pin.start)))
            if abs(bars[q, 0] - pin.start) > 1e-3 or abs(bars[q, 1] - pin.end) > 1e-3:
                raise MethodError(f"pin {pin.start:.3f}-{pin.end:.3f} s ({pin.segment}) is not a bar of the song")
            out[q] = self.library.index(pin.segment)
        return out

    def gaps(self) -> list[tuple[float, float, Pin | None, Pin | None]]:
        """The free spans of the danced part of the song: (start, end, pin before, pin after)."""
        bars = self.bars
        t, before, out = float(bars[0, 0]), None, []
        for pin in sorted(self.pins, key=lambda p: p.start):
            if pin.start > t + 1e-6:
                out.append((t, pin.start, before, pin))
            t, before = max(t, pin.end), pin
        if bars[-1, 1] > t + 1e-6:
            out.append((t, float(bars[-1, 1]), before, None))
        return out


class Method:
    """Base class of the generation methods (see the module docstring)."""

    name: ClassVar[str] = ""
    title: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    PARAMETERS: ClassVar[tuple[Parameter, ...]] = ()

    def __init__(self, **params: Any) -> None:
        known = {p.name: p for p in self.PARAMETERS}
        unknown = set(params) - set(known)
        if unknown:
            raise MethodError(f"method {self.name}: unknown parameter {sorted(unknown)[0]!r}; "
                              f"it has {', '.join(known) or 'none'}")
        self.params = {k: p.check(params.get(k, p.default), self.name) for k, p in known.items()}

    @classmethod
    def unavailable(cls) -> str | None:
        """None when the method can run here, else the one-line reason."""
        return None

    def needs_preparation(self, library: Library) -> bool:
        """Whether ``prepare`` has long one-time work to do for this library (e.g. training)."""
        return False

    def prepare(self, library: Library, progress=None) -> None:
        """Do the one-time work for a library, reporting ``progress(fraction, message)``;
        ``generate`` does it too when it was not done."""

    def generate(self, request: Request) -> Plan:
        raise NotImplementedError

    def prepare_edits(self, request: Request, should_stop=lambda: False) -> None:
        """Idle time after ``generate(request)``: make the next generate after one pin change
        faster, stopping soon once ``should_stop()`` says so (a generate is waiting). Nothing by
        default."""

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        raise NotImplementedError

    def candidates(self, request: Request, bar: int) -> tuple[np.ndarray, np.ndarray]:
        """rel(q, m) [M] and the segments [M] bool that may fill bar q: by default the authoring
        paper's loudness relevance and the stretch range."""
        lib = request.library
        q0, q1 = request.bars[bar]
        fits = fits_stretch(stretch_factors([q1 - q0], lib.features.duration))[0] & request.allowed_mask()
        return relevance(request.song.bar_rms, bar, lib), fits

    def plan(self, placements: list[Placement], total_cost: float, bar_based: bool) -> Plan:
        """The method's Plan with the default join windows."""
        return Plan(self.name, dict(self.params), placements, None if total_cost is None else float(total_cost),
                    bar_based).with_blends(TRANSITION)


def pin_placement(request: Request, pin: Pin, cost: dict | None = None) -> Placement:
    """The pinned segment stretched onto its span."""
    lib = request.library
    return lib.segment_placement(lib.index(pin.segment), pin.start, pin.end, pinned=True, cost=cost)
