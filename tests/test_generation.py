"""One Generate, one path (``core.generation``): every method of the registry, from the document
and from the studio's method box, with pins, a tag filter and a pin change."""
import logging
import threading

import numpy as np
import pytest

from core.errors import Cancelled
from core.generation import GenerationJob, logged_warnings, time_left, with_time_left
from core.methods import METHODS
from core.project import Project

# tiny trainings: what the contract needs is that the method runs, not that it dances well
QUICK = {"two-level": {"epochs": 2, "autoencoder_epochs": 4}}


def available(name):
    return pytest.param(name, marks=pytest.mark.skipif(METHODS[name].unavailable() is not None,
                                                       reason=f"{name} unavailable here"))


EVERY_METHOD = [available(name) for name in METHODS]


@pytest.fixture
def project(demo_song_path, demo_library):
    def make(method):
        p = Project(song_path=str(demo_song_path), method=method,
                    method_parameters={method: dict(QUICK.get(method, {}))})
        p.library = demo_library
        return p
    return make


@pytest.mark.parametrize("method", EVERY_METHOD)
def test_every_method_generates_through_the_one_path_with_pins_a_filter_and_a_pin_change(project, method):
    p = project(method)
    lib = p.library
    bars = p.song.grid.bars
    free = p.generation_job().run()
    assert free.plan.method == method and free.dance.plan is free.plan
    assert free.plan.start == pytest.approx(bars[0, 0]) and free.plan.end == pytest.approx(bars[-1, 1])

    p.pins = {3: lib.segments[12].id}
    p.adopt(p.generation_job().run())
    assert p.bar_placement(3).pinned and p.bar_placement(3).segment == lib.segments[12].id

    p.tags = {"demo": "yes"}
    p.pins = {3: next(s.id for s in lib.segments if lib.dances[s.dance].tags == {"demo": "yes"})}
    filtered = p.generation_job().run()
    assert all(lib.dances[lib.dance_index(x.dance, x.mirrored)].tags == {"demo": "yes"}
               for x in filtered.plan.placements)

    job = p.generation_job()
    job.prepare_edits()
    p.pins = {5: p.pins[3]}  # the pin moved: the next job has the new request
    moved = p.generation_job().run()
    placement = moved.plan.placements[moved.plan.index_at(0.5 * (bars[5, 0] + bars[5, 1]))]
    assert placement.pinned and placement.segment == p.pins[5]
    report = p.generation_job().report(moved)
    assert report["seam_step_ratio"] > 0 and report["source_largest_step"] > 0


def test_a_job_fixes_the_document_as_it_was_when_made(project):
    p = project("authoring")
    job = p.generation_job()
    p.method = "random"
    p.pins = {0: p.library.segments[3].id}
    made = job.run()
    assert made.plan.method == "authoring" and not any(x.pinned for x in made.plan.placements)


def test_cancelling_a_preparation_stops_it_at_its_next_progress_report(project, monkeypatch):
    p = project("random")
    steps = []

    def prepare(self, library, progress=None):
        for k in range(10):
            progress(k / 10, f"step {k}")
            steps.append(k)
    monkeypatch.setattr(type(p.method_object()), "prepare", prepare)
    with pytest.raises(Cancelled):
        p.generation_job().run(cancelled=lambda: len(steps) >= 3)
    assert steps == [0, 1, 2]


def test_warnings_logged_while_a_job_runs_come_back_with_its_result(project, monkeypatch):
    p = project("random")
    method = type(p.method_object())
    made = method.generate

    def warn_and_generate(self, request):
        logging.getLogger("choreo").warning("a cached model was damaged and trained again")
        return made(self, request)
    monkeypatch.setattr(method, "generate", warn_and_generate)
    result = p.generation_job().run()
    assert result.warnings == ["a cached model was damaged and trained again"]


def test_only_the_warnings_of_the_jobs_own_thread_are_kept():
    other = threading.Thread(target=lambda: logging.getLogger("choreo").warning("another worker's"))
    with logged_warnings() as caught:
        other.start()
        other.join()
        logging.getLogger("choreo").warning("mine")
    assert caught == ["mine"]


def test_the_time_left_is_the_elapsed_time_scaled_by_the_work_left():
    assert time_left(10.0, 0.25) == "about 30 s left"
    assert time_left(60.0, 0.25) == "about 3 min left"
    assert time_left(1.0, 0.01) == "" and time_left(5.0, 1.0) == ""
    messages = []
    with_time_left(lambda f, m: messages.append(m))(0.5, "epoch 1 of 2")
    assert messages[0].startswith("epoch 1 of 2 (about ")


def test_a_job_is_what_the_document_runs(project):
    p = project("authoring")
    assert isinstance(p.generation_job(), GenerationJob)
    plan = p.generate()
    assert p.plan is plan and p.stitched().plan is plan


def test_the_seam_step_ratio_flags_a_cut_between_two_moving_sources():
    """Two straight walks at one speed cut together with a jump: the seam's step is the jump."""
    from core.quality import seam_step_ratio, source_steps
    t = np.arange(40, dtype=float)
    walk = np.stack([t, np.zeros(40), np.zeros(40)], axis=1)[:, None, :] * 0.1  # 0.1 a frame
    cut = walk.copy()
    cut[20:] += [0.5, 0.0, 0.0]  # the second piece starts 0.5 further on
    sources = source_steps(cut, np.array([20]))
    assert sources == pytest.approx(0.1)
    assert seam_step_ratio(cut, np.array([20]), sources, frames=3) == pytest.approx(6.0)
    assert seam_step_ratio(walk, np.array([20]), sources, frames=3) == pytest.approx(1.0)
