"""The two-level choreographer as a generation method: the matcher's tempo range, emphases on
beats, pins kept and met on time, the model cache, and the method without PyTorch."""
import logging
import sys

import numpy as np
import pytest

from core.methods.two_level.matcher import LENGTH_RANGE, length_ratios, match
from core.methods.two_level.vocabulary import Vocabulary

EPOCHS, AE_EPOCHS = 10, 40  # enough to generate; the models' learning is tested in test_two_level_models


def vocabulary(rng, W=300, E=8, C=6):
    cluster = rng.integers(0, C, W)
    means = rng.normal(size=(C, E))
    return Vocabulary(dance=rng.integers(0, 5, W), start=np.zeros(W, int), stop=np.full(W, 15),
                      emphasis=np.full(W, 7), beats=rng.uniform(0.5, 2.0, W), lma=rng.normal(size=(W, 16)),
                      embedding=means[cluster] + 0.1 * rng.normal(size=(W, E)), cluster=cluster, means=means)


def test_the_matcher_never_picks_a_word_outside_its_tempo_range():
    rng = np.random.default_rng(0)
    vocab = vocabulary(rng)
    seconds = rng.uniform(0.2, 2.0, len(vocab))
    ratios, _ = length_ratios(vocab, seconds, song_beat=0.5)
    inside = (ratios >= LENGTH_RANGE[0]) & (ratios <= LENGTH_RANGE[1])
    assert inside.any() and not inside.all()
    for _ in range(200):
        w = match(vocab, rng.normal(size=8), ratios, rng.normal(size=16) if rng.random() < 0.5 else None,
                  np.ones(len(vocab), bool))
        assert inside[w]
    assert match(vocab, rng.normal(size=8), ratios, None, ~inside) == -1  # nothing admissible: no pick


def test_a_dance_at_half_the_song_tempo_counts_its_beats_at_the_songs_octave():
    vocab = vocabulary(np.random.default_rng(1), W=1)
    vocab.beats[:] = 1.0
    ratios, beats = length_ratios(vocab, np.array([1.0]), song_beat=0.5)  # one beat of 1 s against 0.5 s beats
    assert ratios[0] == pytest.approx(1.0) and beats[0] == pytest.approx(2.0)


@pytest.fixture(scope="module")
def two_level_plans(demo_song_path, demo_library):
    pytest.importorskip("torch")
    from core.project import Project
    project = Project(song_path=str(demo_song_path), method="two-level",
                      method_parameters={"two-level": {"epochs": EPOCHS, "autoencoder_epochs": AE_EPOCHS}})
    free = project.generation_job().run().plan
    ids = [s.id for s in project.library.segments]
    project.pins = {2: ids[10], 6: ids[33]}
    pinned = project.generation_job().run().plan
    return project, free, pinned


def test_every_kept_emphasis_lands_on_a_beat_within_one_frame(two_level_plans):
    project, free, _ = two_level_plans
    beats, fps = project.song.grid.beats, project.library.fps
    words = [p for p in free.placements if "emphasis" in p.warp]
    assert len(words) > 0.5 * len(free.placements)
    for p in words:
        at = p.warp["emphasis"]
        assert np.abs(beats - at).min() <= 1.0 / fps
        assert at in p.warp["target"]  # a knot: the source emphasis frame plays exactly then
        assert p.start < at < p.end


def test_pins_are_danced_as_they_are_and_the_words_before_meet_them_on_time(two_level_plans):
    project, _, plan = two_level_plans
    bars = project.song.grid.bars
    for q, segment in project.pins.items():
        i = next(i for i, p in enumerate(plan.placements) if p.pinned and p.segment == segment)
        p = plan.placements[i]
        assert (p.start, p.end) == (pytest.approx(bars[q, 0]), pytest.approx(bars[q, 1]))
        assert plan.placements[i - 1].end == pytest.approx(p.start)  # met on time, no gap, no overlap
    assert plan.start == pytest.approx(bars[0, 0]) and plan.end == pytest.approx(bars[-1, 1])
    project.set_plan(plan)
    motion, _ = project.dance()
    assert motion.duration == pytest.approx(project.song.features.duration, abs=0.05)


def test_a_damaged_model_file_is_reported_and_retrained(demo_library, caplog):
    pytest.importorskip("torch")
    from core.methods.two_level import vocabulary as v
    path = v.model_path(demo_library, EPOCHS, AE_EPOCHS)
    assert path.is_file()  # trained by the fixture above
    path.write_bytes(b"not a model")
    with caplog.at_level(logging.WARNING, logger="choreo"):
        models = v.library_models(demo_library, EPOCHS, autoencoder_epochs=AE_EPOCHS)
    assert "not a usable two-level model" in caplog.text and "training the models again" in caplog.text
    assert v.load_models(path)["transformer"].context == models["transformer"].context  # replaced by a good one


def test_without_pytorch_the_method_is_listed_as_unavailable_with_the_reason(monkeypatch):
    from core.methods import describe_methods, make_method
    from core.methods.base import MethodError
    monkeypatch.setitem(sys.modules, "torch", None)
    entry = next(m for m in describe_methods() if m["name"] == "two-level")
    assert "choreo-studio[transformer]" in entry["unavailable"]
    with pytest.raises(MethodError, match="unavailable"):
        make_method("two-level")


def test_the_synchroniser_cuts_an_overlap_in_its_middle_and_cross_fades_it():
    from core.methods.two_level.synchroniser import join, timed_word
    a = timed_word(0, 10.0, 11.0, 10.5, 1.0, beat=2.0)  # 1.5-2.5 s, emphasis at 2.0
    b = timed_word(1, 20.0, 21.0, 20.4, 1.0, beat=2.8)  # 2.4-3.4 s: overlaps a by 0.1 s
    assert join(a, b)
    assert a.end == b.start == pytest.approx(2.45) and b.join == "slerp"
    assert a.blend_out == pytest.approx(0.05) and b.blend_in == pytest.approx(0.05)
    assert a.target[1] == 2.0 and b.target[1] == 2.8  # both emphases stay on their beats
    assert b.source_at(2.45) == pytest.approx(20.05)


def test_the_synchroniser_drops_a_word_whose_emphasis_the_overlap_reaches_and_holds_across_a_gap():
    from core.methods.two_level.synchroniser import HOLD, join, timed_word
    a = timed_word(0, 10.0, 11.0, 10.2, 1.0, beat=2.0)  # 1.8-2.8 s
    assert not join(a, timed_word(1, 20.0, 21.0, 20.9, 1.0, beat=2.5))  # its emphasis at 2.5 < a's end
    c = timed_word(2, 30.0, 31.0, 30.1, 1.0, beat=3.6)  # 3.5-4.5 s: 0.7 s after a ends
    assert join(a, c) and c.join == "slerp-hold" and a.end == c.start == pytest.approx(3.5)
    assert a.source[-2:] == pytest.approx([11.0, 11.0 + HOLD]) and a.blend_out == pytest.approx(0.7)


def test_a_plan_of_the_choreographer_says_it_minimises_no_cost(two_level_plans):
    """No "total cost 0.000": the plan's cost is none, in its JSON too, and reads back so."""
    from core.plan import Plan, cost_text
    _, free, _ = two_level_plans
    assert free.total_cost is None and cost_text(free) == ""
    data = free.to_json()
    assert data["total_cost"] is None
    import json
    assert Plan.from_json(json.loads(json.dumps(data))).total_cost is None
