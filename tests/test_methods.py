"""Every generation method behind one interface: pins kept, plans saved, loaded and exported."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.connect import connect_cost_matrix
from core.fill import Filler
from core.methods import METHODS, MethodError, describe_methods, make_method, parse_params
from core.methods.random_walk import connect_threshold
from core.motion.bvh import read_bvh, write_bvh
from core.motion.kinematics import resample
from core.project import Project

ALL = list(METHODS)


@pytest.fixture
def project(demo_song_path, demo_library):
    def make(method, pins=None, **params):
        p = Project(song_path=str(demo_song_path), method=method, method_parameters={method: params})
        p.library = demo_library
        p.pins = dict(pins or {})
        return p
    return make


def pinned_frames(motion, bar):
    a, b = bar
    return np.arange(int(np.ceil(a * motion.fps - 1e-9)), int(np.ceil(b * motion.fps - 1e-9)))


@pytest.mark.parametrize("method", ALL)
def test_every_method_dances_a_pinned_bar_with_the_pinned_segments_own_rotations(project, demo_library, method):
    lib = demo_library
    pins = {2: lib.segments[40].id, 9: lib.segments[101].id, 10: lib.segments[7].id}
    p = project(method, pins)
    plan = p.generate()
    motion, _ = p.dance()
    bars = p.song.grid.bars
    assert plan.method == method and plan.start == pytest.approx(bars[0, 0]) and plan.end == pytest.approx(bars[-1, 1])
    for q, seg in pins.items():
        placement = p.bar_placement(q)
        assert placement.pinned and placement.segment == seg
        assert (placement.start, placement.end) == pytest.approx(tuple(bars[q]))
        # outside the join windows: the segment's own joint rotations, resized to the bar
        frames = pinned_frames(motion, bars[q] + [placement.blend_in, -placement.blend_out])
        s = lib.segments[lib.index(seg)]
        clip = lib.dance_of(lib.index(seg)).motion.frames(s.start, s.stop + 1)  # up to the frame after it
        t = (frames / motion.fps - bars[q, 0]) / (bars[q, 1] - bars[q, 0]) * (s.stop - s.start) / motion.fps
        expected = resample(clip, t).rotations
        got = motion.rotations[frames]
        dots = np.abs(np.sum(got[:, 1:] * expected[:, 1:], axis=-1))
        assert dots.min() > 1 - 1e-9
        # the root only turns by one heading for the whole span
        turn = Rotation.from_quat(got[:, 0]) * Rotation.from_quat(expected[:, 0]).inv()
        rotvec = turn.as_rotvec()
        assert np.abs(rotvec[:, [0, 2]]).max() < 1e-6 and np.ptp(rotvec[:, 1]) < 1e-6


def test_pin_between_two_pins_is_corrected_on_neither_side(project, demo_library):
    lib = demo_library
    p = project("authoring", {3: lib.segments[5].id, 4: lib.segments[60].id})
    plan = p.generate()
    assert plan.placements[2].blend_out > 0 and plan.placements[3].blend_in == 0
    assert plan.placements[4].blend_in > 0 and plan.placements[5].blend_in > 0  # both pinned: the later one


@pytest.mark.parametrize("method", ALL)
def test_every_methods_plan_saves_loads_and_exports(project, demo_library, method, tmp_path):
    p = project(method, {4: demo_library.segments[12].id})
    plan = p.generate()
    p.save(tmp_path / "p.choreo")
    again = Project.load(tmp_path / "p.choreo")
    again.library = demo_library
    assert again.method == method and again.restore_plan().to_json() == plan.to_json()
    motion, _ = again.dance()
    write_bvh(tmp_path / "d.bvh", motion)
    back = read_bvh(tmp_path / "d.bvh")
    assert back.n_frames == motion.n_frames and back.skeleton.names == motion.skeleton.names
    from core.export.video import export_video, frame_count
    out = export_video(motion.frames(0, 12), tmp_path / "d.mp4", p.song_path, (64, 48), 30.0)
    assert out.stat().st_size > 0 and frame_count(12 / motion.fps, 30.0) == 12


def test_authoring_step_is_the_fill_of_one_bar_after_a_pinned_one(project, demo_library):
    p = project("authoring")
    request = p.request()
    song, lib = p.song, demo_library
    bars = song.grid.bars
    method = p.method_object()
    for q, m0 in ((5, 17), (12, 90)):
        previous = lib.segment_placement(m0, *bars[q - 1])
        step = method.step(request, previous, *bars[q])
        two = Filler(lib, song.bar_climax[q - 1:q + 1], bars[q - 1:q + 1, 1] - bars[q - 1:q + 1, 0])
        assert step.segment == lib.segments[two.solve({0: m0}).segments[1]].id
        assert (step.start, step.end) == tuple(bars[q])


@pytest.mark.parametrize("method", ALL)
def test_every_method_steps_to_a_placement_on_the_asked_span(project, demo_library, method):
    p = project(method)
    request, bars = p.request(), p.song.grid.bars
    first = p.method_object().step(request, None, *bars[0])
    second = p.method_object().step(request, first, *bars[1])
    for placement, bar in ((first, bars[0]), (second, bars[1])):
        assert (placement.start, placement.end) == pytest.approx(tuple(bar))
        demo_library.dance_index(placement.dance, placement.mirrored)
    assert second.segment != first.segment or second.segment is None


def test_random_walk_follows_graph_edges_and_its_seed(project, demo_library):
    from core.fill import fits_stretch, stretch_factors
    lib = demo_library
    p = project("random", seed=3)
    a = p.generate()
    b = project("random", seed=3).generate()
    c = project("random", seed=4).generate()
    assert a.segment_ids == b.segment_ids and a.segment_ids != c.segment_ids
    threshold = connect_threshold(lib, 0.2)
    f = lib.features
    C = connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate)
    bars = p.song.grid.bars
    fits = fits_stretch(stretch_factors(bars[:, 1] - bars[:, 0], lib.features.duration))
    idx = [lib.index(i) for i in a.segment_ids]
    for q in range(1, len(idx)):
        admissible = fits[q].copy()
        admissible[idx[max(0, q - 7):q]] = False  # nothing played in the last 8 bars
        assert admissible[idx[q]]
        edges = admissible & (C[idx[q - 1]] < threshold)
        if edges.any():
            assert edges[idx[q]]  # a successor along an edge of the motion graph
        else:
            assert C[idx[q - 1], idx[q]] == C[idx[q - 1]][admissible].min()  # a dead end: the best jump


def test_the_random_threshold_is_the_quantile_of_all_pairs(demo_library):
    f = demo_library.features
    C = connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate).astype(float)
    off = C[~np.eye(len(C), dtype=bool)]
    assert connect_threshold(demo_library, 0.3) == pytest.approx(np.quantile(off, 0.3), rel=0.05)


def test_methods_are_listed_with_parameters_and_bad_parameters_are_named():
    described = {m["name"]: m for m in describe_methods()}
    assert set(described) == set(ALL)
    assert {p["name"]: p["default"] for p in described["authoring"]["parameters"]}["beta"] == 0.5
    assert parse_params("similarity", ["unit=bar", "per_cluster=5"]) == {"unit": "bar", "per_cluster": 5}
    with pytest.raises(MethodError, match="unit"):
        parse_params("similarity", ["unit=beat"])
    with pytest.raises(MethodError, match="beta"):
        make_method("authoring", {"beta": 2.0})
    with pytest.raises(MethodError, match="nope"):
        make_method("nope")


def test_a_version_1_project_loads_its_parameters_and_plan_of_ids(project, demo_library, tmp_path):
    p = project("authoring")
    ids = p.generate().segment_ids
    v1 = {"format": "choreo-project", "version": 1, "song": p.song_path, "library": None,
          "grid": {"beats_per_bar": 4, "first_downbeat": None, "tempo_factor": 1.0}, "pins": {"3": ids[3]},
          "likes": {}, "feedback": {}, "parameters": {"beta": 0.7, "rho": 0.4, "count": 5, "stretch_weight": 0.2},
          "plan": ids}
    (tmp_path / "old.choreo").write_text(json.dumps(v1))
    old = Project.load(tmp_path / "old.choreo")
    old.library = demo_library
    assert old.parameters_of("authoring")["beta"] == 0.7 and old.rho == 0.4 and old.count == 5
    plan = old.restore_plan()
    assert plan.segment_ids == ids and plan.placements[3].pinned
    assert old.to_json()["version"] == 2 and old.to_json()["plan"]["placements"][3]["segment"] == ids[3]


def test_a_project_with_a_broken_plan_loads_without_it_naming_the_placement_and_field(project, tmp_path):
    p = project("random")
    p.generate()
    data = p.to_json()
    data["plan"]["placements"][5]["source_end"] = "soon"
    (tmp_path / "bad.choreo").write_text(json.dumps(data))
    loaded = Project.load(tmp_path / "bad.choreo")
    assert loaded.saved_plan is None and loaded.method == "random"
    assert loaded.load_warnings == [f"{tmp_path / 'bad.choreo'}: field 'plan' dropped: plan: placement 5: "
                                    "field 'source_end' must be a finite number, not 'soon'"]
