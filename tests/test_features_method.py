"""Perceptual feature matching (Kim 2009): features with known answers, an exact search on small
graphs, correlations, and a repeated song danced with repeated moves."""
import itertools

import numpy as np
import pytest

from conftest import SR, click_track
from core.methods.features import FeatureMatching, library_correlations
from core.motion.perceptual import MOTION_NAMES, footsteps, motion_features
from core.music.features import TZ_NAMES, tzanetakis_features


def tz(y, spans, windows):
    return dict(zip(TZ_NAMES, tzanetakis_features(y, SR, np.array(spans), np.array(windows))[0]))


@pytest.mark.parametrize("bpm", [90.0, 120.0, 150.0])
def test_a_click_tracks_beat_histogram_peaks_at_its_tempo(bpm):
    f = tz(click_track(bpm, 16.0, beats_per_bar=1), [[4.0, 6.0]], [[0.0, 16.0]])
    assert f["beat_P1"] == pytest.approx(bpm, rel=0.03)


@pytest.mark.parametrize("freq, midi, fifths", [(440.0, 69, 3), (261.63, 60, 0), (392.0, 67, 1)])
def test_a_pure_tones_pitch_histogram_peaks_at_its_note(freq, midi, fifths):
    y = np.sin(2 * np.pi * freq * np.arange(6 * SR) / SR).astype(np.float32)
    f = tz(y, [[1.0, 3.0]], [[0.0, 6.0]])
    assert f["pitch_UP0"] == midi and f["pitch_FP0"] == fifths  # folded in fifths: C 0, G 1, D 2, A 3
    assert f["centroid_mean"] == pytest.approx(freq, rel=0.03)


def still_body(demo_library, n):
    from core.motion.kinematics import joint_positions
    return np.repeat(joint_positions(demo_library.dances[0].motion.frames(0, 1)), n, axis=0)


def test_a_hand_moving_in_a_circle_has_the_expected_span_and_direction_change(demo_library):
    roles, fps, n = demo_library.roles, 30.0, 90
    pos = still_body(demo_library, n)
    scale = demo_library.skeleton.scale()
    pelvis = pos[0, roles["pelvis"]]
    omega, radius = 2 * np.pi, 0.3 * scale  # one turn per second, in the ground plane around the pelvis
    t = np.arange(n) / fps
    pos[:, roles["left_hand"]] = pelvis + radius * np.stack([np.cos(omega * t), np.zeros(n), np.sin(omega * t)], 1)
    f = dict(zip(MOTION_NAMES, motion_features(pos, roles, fps, scale, [10], [80])[0]))
    others = [np.linalg.norm(pos[0, roles[k]] - pelvis) / scale for k in ("head", "right_hand", "left_foot", "right_foot")]
    assert f["span_mean"] == pytest.approx((0.3 + sum(others)) / 5, rel=1e-3)
    assert f["span_range"] == pytest.approx(0.0, abs=1e-9)
    assert f["direction_change_mean"] == pytest.approx(omega, rel=0.01)  # the only moving joint turns at omega
    assert f["velocity_mean"] == pytest.approx(omega * 0.3 / len(pos[0]), rel=0.01)


def test_footsteps_of_a_synthetic_walk_are_counted_exactly(demo_library):
    roles, fps, n = demo_library.roles, 30.0, 240
    pos = still_body(demo_library, n)
    scale = demo_library.skeleton.scale()
    t = np.arange(n) / fps
    for side, phase in (("left", 0.0), ("right", 0.5)):
        # each foot: planted for 0.5 s, then lifted 10 cm and carried forward for 0.5 s; 4 steps each
        swing = ((t + phase) % 1.0) >= 0.5
        lift = np.where(swing, 0.1 * scale * np.sin(np.pi * (((t + phase) % 1.0) - 0.5) / 0.5), 0.0)
        ahead = 0.4 * scale * (np.floor(t + phase) + np.where(swing, ((t + phase) % 1.0 - 0.5) / 0.5, 0.0))
        for joint in (f"{side}_foot", f"{side}_toe"):
            pos[:, roles[joint], 1] += lift
            pos[:, roles[joint], 2] += ahead
    steps = footsteps(pos, roles, fps, scale)
    # plants begin at t = 0 (left), 0.5 (right), 1.0, 1.5, ... within 8 s: 16, the right foot's first at 0.5 s
    assert len(steps) == 16
    assert list(motion_features(pos, roles, fps, scale, [0, 120], [120, 240])[:, -1]) == [8, 8]


def small_context(seed, M=6, K=5, k=3):
    rng = np.random.default_rng(seed)
    music = rng.standard_normal((K, 4))
    motion = rng.standard_normal((M, 5))
    succ = np.array([rng.choice([j for j in range(M) if j != i], size=k, replace=False) for i in range(M)])
    return {"d_music": np.abs(music[:, None] - music[None]).mean(-1), "motion": motion,
            "repeats": np.zeros((K, K), bool), "fits": np.ones((K, M), bool), "succ": succ, "corr": None,
            "unit_n": np.ones(K, int), "unit_of": {1: np.arange(M)}, "unit_end": np.arange(M)}


@pytest.mark.parametrize("seed", range(4))
def test_the_search_finds_the_best_path_of_a_small_graph_with_a_narrow_beam(seed):
    ctx = small_context(seed)
    K, M = ctx["d_music"].shape[0], len(ctx["motion"])
    method = FeatureMatching(beam=2, keep=1, repeat_window=2)
    paths = [p for p in itertools.product(range(M), repeat=K)
             if all(p[q + 1] in ctx["succ"][p[q]] for q in range(K - 1))
             and all(p[q] != p[q + 1] for q in range(K - 1))]
    assert len(paths) > 10 * method.params["beam"]
    best = min(method.progression_cost(ctx, list(p)) for p in paths)
    (cost, seq), = method.search(ctx, K, {})
    assert method.last_search["exhausted"]
    assert cost == pytest.approx(best) and method.progression_cost(ctx, seq) == pytest.approx(best)


def test_correlations_find_a_motion_feature_that_follows_a_music_feature(demo_library):
    from dataclasses import replace
    f = demo_library.features
    motion = f.motion.copy()
    motion[:, MOTION_NAMES.index("velocity_mean")] = 3.0 * f.music[:, TZ_NAMES.index("rms_mean")] + 1.0
    lib = replace(demo_library, features=replace(f, motion=motion))
    corr = library_correlations(lib, 0.5)
    pairs = {(int(g), int(m)): r for g, m, r in corr.level}
    assert pairs[(TZ_NAMES.index("rms_mean"), MOTION_NAMES.index("velocity_mean"))] == pytest.approx(1.0)
    assert all(abs(r) >= 0.5 for _, _, r in corr.level)


def test_units_of_four_bars_dance_runs_of_four_consecutive_source_bars(demo_library, demo_song_path):
    from core.project import Project
    p = Project(song_path=str(demo_song_path), method="features", method_parameters={"features": {"unit_bars": 4}})
    p.library = demo_library
    pinned = demo_library.segments[50].id
    p.pins = {6: pinned}
    plan = p.generate()
    seg = [demo_library.index(i) for i in plan.segment_ids]
    src = [(demo_library.segments[m].dance, demo_library.segments[m].bar) for m in seg]
    units = p.method_object().song_units(p.song.n_bars, {6: 50})
    assert units[:3] == [(0, 4), (4, 2), (6, 1)]  # cut at the pin
    assert plan.placements[6].segment == pinned
    for a, k in units:
        run = src[a:a + k]
        assert all(d == run[0][0] and b == run[0][1] + i for i, (d, b) in enumerate(run))


def test_a_song_that_repeats_itself_gets_repeated_moves(demo_library, tmp_path, capsys):
    import soundfile as sf
    from core.project import Project
    from resources.demo import synth_music
    energy = np.array([0.3, 0.5, 1.0, 0.8, 0.25, 1.0, 0.6, 0.9, 0.4, 1.0, 0.7, 0.5])
    half = synth_music(118.0, energy, seed=77)
    sf.write(str(tmp_path / "twice.wav"), np.concatenate([half, half]), SR)
    reuse = {}
    for method in ("features", "authoring"):
        p = Project(song_path=str(tmp_path / "twice.wav"), method=method)
        p.library = demo_library
        seg = p.generate().segment_ids
        bars = p.song.grid.bars
        offset = int(np.argmin(np.abs(bars[:, 0] - (bars[0, 0] + len(half) / SR))))
        reuse[method] = np.mean([seg[q] == seg[q + offset] for q in range(len(seg) - offset)])
    with capsys.disabled():
        print(f"\nsecond-half bars reusing the first half's move: features {reuse['features']:.2f}, "
              f"authoring {reuse['authoring']:.2f}")
    assert reuse["features"] >= 0.5


def test_a_library_without_music_is_ranked_by_progression_alone_and_says_so(demo_song_path, tmp_path, caplog):
    from core.project import Project
    from resources.demo import demo_library_folder
    for bvh in sorted(demo_library_folder().glob("*.bvh"))[:3]:
        (tmp_path / bvh.name).write_bytes(bvh.read_bytes())
        (tmp_path / bvh.with_suffix(".json").name).write_text('{"bpm": 110}')
    p = Project(song_path=str(demo_song_path), library_path=str(tmp_path), method="features")
    with caplog.at_level("WARNING", logger="choreo"):
        plan = p.generate()
    assert "no correlations: ranking by progression alone" in caplog.text
    assert len(plan.placements) == p.song.n_bars
