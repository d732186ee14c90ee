"""One Generate, from the document to the dance: the one path the studio and the command line share.

``Project.generation_job()`` makes a ``GenerationJob``. The job fixes what it computes
when it is made (the method with its parameters, the library, the request), so the
document may change while the job runs on a worker. Its stages, in order:

- ``run(progress, cancelled)``: the method's one-time preparation for the library
  (``Method.prepare``, e.g. training, with progress and an estimate of the time left;
  ``cancelled()`` is asked at every progress report and stops it with ``Cancelled``),
  then ``Method.generate`` and the stitch: a ``Generated``;
- ``stitched(plan)``: the same result for a plan made elsewhere (a saved plan restored);
- ``report(generated)``: the quality report of that dance;
- ``prepare_edits(should_stop)``: the method's idle work that makes the next pin change fast.

Warnings the engine logs while ``run`` works (the ``choreo`` logger: a damaged cached
model retrained, a library without music) are kept on the result, so that the studio can
show them; the command line prints them as they come.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from .errors import Cancelled
from .logs import logged_warnings
from .plan import Plan

if TYPE_CHECKING:
    from .project import Project, StitchedDance

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class Generated:
    """A plan and its stitched dance, with the warnings logged while they were made."""

    plan: Plan
    dance: "StitchedDance"
    warnings: list[str] = field(default_factory=list)


def time_left(elapsed: float, fraction: float) -> str:
    """'about N s left' (or minutes) for work ``fraction`` done in ``elapsed`` seconds; '' too early to say."""
    if fraction < 0.02 or fraction >= 1.0:
        return ""
    left = elapsed * (1.0 - fraction) / fraction
    return f"about {left / 60:.0f} min left" if left >= 90 else f"about {left:.0f} s left"


def with_time_left(progress: Progress | None, cancelled: Callable[[], bool] = lambda: False) -> Progress:
    """``progress`` whose messages end with the time left; raises ``Cancelled`` when ``cancelled()``."""
    start = time.monotonic()

    def report(fraction: float, message: str) -> None:
        if cancelled():
            raise Cancelled("the preparation was cancelled")
        if progress is not None:
            eta = time_left(time.monotonic() - start, fraction)
            progress(fraction, f"{message} ({eta})" if eta else message)
    return report


class GenerationJob:
    """What one Generate computes (see the module docstring)."""

    def __init__(self, project: "Project") -> None:
        self.project = project
        self.method = project.method_object()
        self.library = project.library
        self.request = project.request()

    def needs_preparation(self) -> bool:
        """Whether ``run`` starts with long one-time work (a model to train on this library)."""
        return self.method.needs_preparation(self.library)

    def run(self, progress: Progress | None = None, cancelled: Callable[[], bool] = lambda: False) -> Generated:
        """Prepare the method, generate the plan with every pin kept, stitch it."""
        with logged_warnings() as warnings:
            self.method.prepare(self.library, with_time_left(progress, cancelled))
            if cancelled():
                raise Cancelled("the generation was cancelled")
            plan = self.method.generate(self.request)
            dance = self.project.stitch_plan(plan)
        return Generated(plan, dance, warnings)

    def stitched(self, plan: Plan) -> Generated:
        """``plan`` (made elsewhere, e.g. restored from the project file) stitched as ``run`` does."""
        return Generated(plan, self.project.stitch_plan(plan))

    def report(self, generated: Generated) -> dict:
        """The quality report of the generated dance (``Project.dance_quality``)."""
        return self.project.dance_quality(generated.dance)

    def prepare_edits(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """The method's idle work after this job's generate (``Method.prepare_edits``)."""
        self.method.prepare_edits(self.request, should_stop)
