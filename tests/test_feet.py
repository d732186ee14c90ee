"""Foot contacts with hysteresis, and planted feet held by two-bone leg IK."""
import numpy as np
import pytest

from core.motion.feet import foot_contacts, hold_planted_feet, hysteresis
from core.motion.kinematics import joint_positions
from core.motion.skeleton import Motion


def test_hysteresis_starts_on_the_strict_test_and_ends_on_the_loose_one():
    start = np.array([0, 1, 0, 0, 0, 0, 1, 0, 0], bool)
    stay = np.array([0, 1, 1, 1, 0, 1, 1, 1, 0], bool)
    assert hysteresis(start, stay).astype(int).tolist() == [0, 1, 1, 1, 0, 0, 1, 1, 0]


def standing(demo_library, n=60):
    """The demo skeleton standing still with its knees bent (thighs 25 degrees forward, shins 50 back)."""
    from scipy.spatial.transform import Rotation
    sk, roles = demo_library.skeleton, demo_library.roles
    rotations = np.zeros((n, sk.n_joints, 4))
    rotations[..., 3] = 1.0
    for side in ("left", "right"):
        rotations[:, roles[f"{side}_hip"]] = Rotation.from_euler("x", -25, degrees=True).as_quat()
        rotations[:, roles[f"{side}_knee"]] = Rotation.from_euler("x", 50, degrees=True).as_quat()
        rotations[:, roles[f"{side}_foot"]] = Rotation.from_euler("x", -25, degrees=True).as_quat()
    translations = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    translations[:, 0] = [0.0, 90.0, 0.0]
    return rotations, translations


def test_a_foot_that_does_not_slide_is_left_exactly_as_it_is(demo_library):
    rotations, translations = standing(demo_library)
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    pos = joint_positions(motion)
    contacts = foot_contacts(pos, demo_library.roles, 30.0, motion.skeleton.scale())
    assert contacts.all()
    held = hold_planted_feet(motion, contacts, demo_library.roles)
    assert np.array_equal(held.rotations, motion.rotations)


def test_a_sliding_planted_foot_is_held_where_it_landed_with_the_legs_bones_intact(demo_library):
    rotations, translations = standing(demo_library)
    translations[:, 0, 0] += np.linspace(0, 8.0, len(translations))  # the body drifts 8 cm in 2 s
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    roles = demo_library.roles
    contacts = np.ones((len(rotations), 2), bool)
    held = hold_planted_feet(motion, contacts, roles)
    before, after = joint_positions(motion), joint_positions(held)
    for side in ("left", "right"):
        ankle, knee, hip = roles[f"{side}_foot"], roles[f"{side}_knee"], roles[f"{side}_hip"]
        assert np.abs(after[:, ankle] - before[0, ankle]).max() < 1e-6 * motion.skeleton.scale()
        for a, b in ((hip, knee), (knee, ankle)):
            length = np.linalg.norm(after[:, a] - after[:, b], axis=1)
            assert np.allclose(length, np.linalg.norm(before[0, a] - before[0, b]))
        # the foot keeps its world orientation, so the toe moves with the held ankle
        toe = roles[f"{side}_toe"]
        assert np.abs(after[:, toe] - before[0, toe]).max() < 1e-6 * motion.skeleton.scale()
    # the upper body still drifts: only the legs changed
    assert np.allclose(after[:, roles["head"]], before[:, roles["head"]])


def test_a_target_out_of_reach_stops_short_instead_of_snapping_the_knee(demo_library):
    rotations, translations = standing(demo_library, n=20)
    translations[:, 0, 1] += np.linspace(0, 30.0, len(translations))  # the body rises 30 cm: too far
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    roles = demo_library.roles
    held = joint_positions(hold_planted_feet(motion, np.ones((20, 2), bool), roles))
    hip, knee, ankle = roles["left_hip"], roles["left_knee"], roles["left_foot"]
    reach = np.linalg.norm(held[:, ankle] - held[:, hip], axis=1)
    leg = np.linalg.norm(held[0, knee] - held[0, hip]) + np.linalg.norm(held[0, ankle] - held[0, knee])
    assert reach.max() <= 0.999 * leg + 1e-6 and np.isfinite(held).all()


def test_stitched_dances_skate_less_than_their_sources(demo_library, demo_song_path):
    from core.project import Project
    p = Project(song_path=str(demo_song_path))
    p.library = demo_library
    p.generate()
    report = p.quality_report()
    assert report["foot_skating"] < report["foot_skating_sources"]
    assert report["foot_skating_library"] == pytest.approx(
        np.mean([__import__("core.quality", fromlist=["foot_skating"]).foot_skating(d.motion, demo_library.roles)
                 for d in demo_library.dances]))


def test_on_real_mocap_the_dance_skates_no_more_than_the_librarys_own_dances(shared_bvh_dir, tmp_path, demo_song_path):
    from core.library import build_library
    from core.project import Project
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    p = Project(song_path=str(demo_song_path))
    p.library = build_library(tmp_path, bpm=120)
    p.generate()
    report = p.quality_report()
    assert report["foot_skating"] <= report["foot_skating_library"]
    assert report["foot_skating"] <= report["foot_skating_sources"]


def test_a_rate_limited_correction_ramps_at_the_step_and_is_zero_where_it_must_be():
    from core.motion.feet import rate_limited
    wanted = np.zeros((40, 3))
    wanted[5:30, 0] = 10.0  # a hold of 10 from frame 5 to 29
    wanted[18:30, 0] = 16.0  # whose held point jumps by 6 at frame 18
    out = rate_limited(wanted, ~wanted.any(axis=1), step=2.0)[:, 0]
    assert out[:5].tolist() == [0.0] * 5 and out[30:].tolist() == [0.0] * 10
    assert out[5:11].tolist() == [2.0, 4.0, 6.0, 8.0, 10.0, 10.0]  # in at the step, capped by the zeros
    assert np.abs(np.diff(out)).max() <= 2.0 + 1e-12  # never a larger step, at the jump or the ends
    assert out[21] == pytest.approx(16.0) and out[29] == pytest.approx(2.0)


def test_a_hold_that_a_pinned_span_ends_early_lets_the_foot_go_at_a_contacts_speed(demo_library):
    """The body drifts 20 cm while the feet are planted; the second half may not be edited (a pin):
    the ankle leaves its held point no faster than CORRECTION_SPEED, not in one frame."""
    from core.motion.feet import CORRECTION_SPEED
    rotations, translations = standing(demo_library, n=90)
    translations[:, 0, 0] += np.linspace(0, 20.0, 90)
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    editable = np.arange(90) < 60
    held = joint_positions(hold_planted_feet(motion, np.ones((90, 2), bool), demo_library.roles, editable))
    ankle = demo_library.roles["left_foot"]
    steps = np.linalg.norm(np.diff(held[:, ankle], axis=0), axis=1)
    own = np.linalg.norm(np.diff(joint_positions(motion)[:, ankle], axis=0), axis=1).max()
    assert steps.max() <= CORRECTION_SPEED * motion.skeleton.scale() / 30.0 + own + 1e-9
    assert np.allclose(held[60:, ankle], joint_positions(motion)[60:, ankle])  # the pinned half as it was
    assert np.abs(held[:20, ankle] - held[0, ankle]).max() < 1e-6 * motion.skeleton.scale()  # held before


def perfume_dance(shared_bvh_dir, tmp_path, method: str):
    """The Perfume captures (each with a 128 bpm click track as its music) as a library, and the
    plan ``method`` makes for a 124 bpm click track with bars 3 and 8 pinned."""
    import soundfile as sf
    from conftest import SR, click_track
    from core.library import build_library
    from core.methods import METHODS
    from core.project import Project
    if METHODS[method].unavailable():
        pytest.skip(METHODS[method].unavailable())
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        (tmp_path / f.name).symlink_to(f)
        sf.write(str(tmp_path / f"{f.stem}.wav"), click_track(bpm=128, seconds=33.0), SR)
    song = tmp_path / "song" / "song.wav"
    song.parent.mkdir()
    sf.write(str(song), click_track(bpm=124, seconds=30.0), SR)
    p = Project(song_path=str(song), method=method, method_parameters={"two-level": {"epochs": 2,
                                                                                   "autoencoder_epochs": 4}})
    lib = p.library = build_library(tmp_path)
    p.pins = {3: lib.segments[5].id, 8: lib.segments[30].id}
    return lib, p.generate(), p


@pytest.mark.parametrize("method", ["authoring", "similarity", "random", "features", "two-level"])
def test_on_real_captures_the_clean_up_moves_no_foot_faster_than_a_contact_near_a_seam(shared_bvh_dir, tmp_path,
                                                                                        method):
    """Every method with two pins on the Perfume captures (each with a click track as its music):
    near any seam, the clean-up adds at most a contact's speed limit to a heel's step from one
    frame to the next (a hold that ended in one frame once made the heels jump 37-54 cm)."""
    from core.motion.feet import CORRECTION_SPEED
    from core.quality import near_seams
    from core.stitch import TRANSITION, assemble
    lib, plan, _ = perfume_dance(shared_bvh_dir, tmp_path, method)
    heels = [lib.roles["left_foot"], lib.roles["right_foot"]]
    steps = {}
    for feet in (True, False):
        motion, seams = assemble(lib, plan, feet=feet)
        pos = joint_positions(motion)[:, heels]
        step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)  # [T - 1, 2]
        steps[feet] = step[near_seams(len(step), seams, int(np.ceil(TRANSITION * motion.fps)))]
    limit = CORRECTION_SPEED * lib.skeleton.scale() / lib.fps
    assert steps[True].max() <= steps[False].max() + limit * (1 + 1e-6)


# -- contacts a dancer would call contacts: synthetic feet whose contact phases are known ------------

FPS, SCALE = 30.0, 100.0  # a skeleton 100 units long (centimetres)


def feet_positions(demo_library, heel: np.ndarray, toe_lead: float = 15.0, toe_lift: float = 1.0) -> np.ndarray:
    """Joint positions [T, J, 3] whose left and right heels follow ``heel`` [T, 2, 3] and whose toes
    lie ``toe_lead`` ahead of them, ``toe_lift`` times as high (other joints at the origin)."""
    roles = demo_library.roles
    pos = np.zeros((len(heel), demo_library.skeleton.n_joints, 3))
    for side, name in enumerate(("left", "right")):
        pos[:, roles[f"{name}_foot"]] = heel[:, side]
        pos[:, roles[f"{name}_toe"]] = heel[:, side] * [1.0, toe_lift, 1.0] + [0.0, 0.0, toe_lead]
    return pos


def walk(seconds: float = 4.0, stance: float = 0.6, swing: float = 0.4, stride: float = 120.0,
         lift: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """Heels [T, 2, 3] of a walk (each foot stands ``stance`` s, then swings ``stride`` forward in
    ``swing`` s, lifted by up to ``lift``; the right half a cycle after the left) and the known
    stance frames [T, 2]."""
    t = np.arange(int(seconds * FPS)) / FPS
    period = stance + swing
    heel, standing = np.zeros((len(t), 2, 3)), np.zeros((len(t), 2), bool)
    for side in range(2):
        phase = (t + side * period / 2) % period
        cycle = np.floor((t + side * period / 2) / period)
        s = np.clip((phase - stance) / swing, 0, 1)  # 0 in stance, 0..1 through the swing
        heel[:, side, 2] = stride * (cycle + 0.5 * (1 - np.cos(np.pi * s)))
        heel[:, side, 1] = lift * np.sin(np.pi * s)
        heel[:, side, 0] = 10.0 * (1 - 2 * side)
        standing[:, side] = phase < stance
    return heel, standing


def runs(on: np.ndarray) -> int:
    return int(np.diff(np.concatenate([[0], on.astype(int)])).clip(0).sum())


def test_a_walk_has_one_contact_per_stance_and_none_in_the_swing(demo_library):
    """The swing's toe clears the floor by a fifth of the heel's lift (2.4 cm), as a walker's does."""
    heel, standing = walk()
    contacts = foot_contacts(feet_positions(demo_library, heel, toe_lift=0.2), demo_library.roles, FPS, SCALE)
    for side in range(2):
        assert runs(contacts[:, side]) == runs(standing[:, side])  # no stance split, none merged
        # a stance is found whole, give or take the two frames where the heel lands or leaves
        assert (contacts[:, side] != standing[:, side]).sum() <= 4 * runs(standing[:, side])
        assert not contacts[heel[:, side, 1] > 0.5 * 12.0, side].any()  # never in mid-swing


def test_a_jump_has_no_contact_in_the_air_and_lands_on_a_new_one(demo_library):
    t = np.arange(int(2.0 * FPS)) / FPS
    air = (t > 0.6) & (t < 1.0)
    height = np.where(air, 4 * 30.0 * (t - 0.6) * (1.0 - t) / 0.4 ** 2, 0.0)  # a 30 cm parabola
    heel = np.zeros((len(t), 2, 3))
    heel[:, :, 1] = height[:, None]
    heel[:, 0, 0], heel[:, 1, 0] = 10.0, -10.0
    contacts = foot_contacts(feet_positions(demo_library, heel), demo_library.roles, FPS, SCALE)
    assert not contacts[height > 0.05 * SCALE].any()
    assert contacts[t < 0.55].all() and contacts[t > 1.05].all()
    assert runs(contacts[:, 0]) == runs(contacts[:, 1]) == 2


def test_a_glide_is_one_contact_that_moves(demo_library):
    """A ballroom glide: the foot stays on the floor and slides 60 cm/s for a second."""
    t = np.arange(int(2.5 * FPS)) / FPS
    s = np.clip((t - 0.5) / 1.0, 0, 1)
    heel = np.zeros((len(t), 2, 3))
    heel[:, 0, 2] = 60.0 * (s - np.sin(2 * np.pi * s) / (2 * np.pi))  # 60 cm, gently in and out
    heel[:, 0, 0], heel[:, 1, 0] = 10.0, -10.0
    contacts = foot_contacts(feet_positions(demo_library, heel), demo_library.roles, FPS, SCALE)
    assert contacts.all()


def gliding(demo_library, speed: float, drift: float = 6.0, n: int = 60):
    """The standing pose sliding forward at ``speed`` (units/s) as placed, and the same with a
    join's drift of ``drift`` sideways added smoothly over the second half (the joined dance)."""
    rotations, translations = standing(demo_library, n)
    translations[:, 0, 2] += speed * np.arange(n) / 30.0
    placed = Motion(demo_library.skeleton, 30.0, rotations, translations)
    joined = translations.copy()
    s = np.clip(np.arange(n) / (n / 2) - 1, 0, 1)
    joined[:, 0, 0] += drift * s * s * (3 - 2 * s)
    return placed, Motion(demo_library.skeleton, 30.0, rotations, joined)


def placed_ankles(motion: Motion, roles) -> tuple[np.ndarray, np.ndarray]:
    from core.motion.kinematics import forward_kinematics
    glob_q, pos = forward_kinematics(motion)
    ankles = [roles["left_foot"], roles["right_foot"]]
    return pos[:, ankles], glob_q[:, ankles]


def test_a_glide_in_the_source_slides_in_the_result_without_the_joins_drift(demo_library):
    from core.motion.feet import GLIDE_SPEED
    roles = demo_library.roles
    speed = 2 * GLIDE_SPEED * demo_library.skeleton.scale()
    placed, joined = gliding(demo_library, speed)
    held = joint_positions(hold_planted_feet(joined, np.ones((60, 2), bool), roles,
                                             placed=placed_ankles(placed, roles)))
    source = joint_positions(placed)
    for side in ("left", "right"):
        ankle, toe = roles[f"{side}_foot"], roles[f"{side}_toe"]
        # the foot glides exactly as in the source: not held still (a stamp), not drifting sideways
        assert np.abs(held[:, ankle] - source[:, ankle]).max() < 1e-6 * demo_library.skeleton.scale()
        assert np.abs(held[:, toe] - source[:, toe]).max() < 1e-6 * demo_library.skeleton.scale()


def test_a_foot_creeping_slower_than_a_glide_is_held_still_then_trails_its_source(demo_library):
    """A planted foot creeping 5 cm/s in the source stands still until it is HOLD_REACH behind,
    then follows that far behind: the creep is taken out, a slow real move is not lost."""
    from core.motion.feet import HOLD_REACH, PLANT_SPEED
    roles = demo_library.roles
    scale = demo_library.skeleton.scale()
    placed, joined = gliding(demo_library, 0.5 * PLANT_SPEED * scale, drift=0.0)
    held = joint_positions(hold_planted_feet(joined, np.ones((60, 2), bool), roles,
                                             placed=placed_ankles(placed, roles)))
    ankle = roles["left_foot"]
    source = joint_positions(placed)[:, ankle]
    behind = np.linalg.norm(source - source[0], axis=1)
    still = behind <= HOLD_REACH * scale
    assert still[:20].all() and not still[-10:].any()
    assert np.abs(held[still, ankle] - held[0, ankle]).max() < 1e-6 * scale
    trailing = np.linalg.norm(held[~still, ankle] - source[~still], axis=1)
    assert np.allclose(trailing, HOLD_REACH * scale)


def test_a_held_leg_keeps_its_knee_bent_forward_through_a_straightening(demo_library):
    """The body moves forward 40 cm and back over planted feet: the legs straighten as far as they
    reach; the knee's angle never passes straight and its plane never flips."""
    from core.motion.feet import _across, knee_directions
    from core.motion.kinematics import forward_kinematics, quat_rotate
    roles = demo_library.roles
    rotations, translations = standing(demo_library, n=90)
    translations[:, 0, 2] += 40.0 * np.sin(np.pi * np.arange(90) / 89)
    translations[:, 0, 1] += 8.0 * np.sin(np.pi * np.arange(90) / 89)
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    knees = knee_directions(Motion(demo_library.skeleton, 30.0, *standing(demo_library, 5)), roles)
    glob_q, pos = forward_kinematics(hold_planted_feet(motion, np.ones((90, 2), bool), roles, knees=knees))
    for side, name in enumerate(("left", "right")):
        hip, knee, ankle = roles[f"{name}_hip"], roles[f"{name}_knee"], roles[f"{name}_foot"]
        thigh, shin = pos[:, hip] - pos[:, knee], pos[:, ankle] - pos[:, knee]
        angle = np.degrees(np.arccos((thigh * shin).sum(1) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(shin, axis=1)))
        assert angle.max() < 180.0 and angle.min() > 30.0
        across = _across(pos[:, hip], pos[:, knee], pos[:, ankle])
        forward = quat_rotate(glob_q[:, hip], np.broadcast_to(knees[side], (90, 3)))
        assert ((across * forward).sum(1) > 0).all()  # on the side the knee bends to, every frame
        assert np.abs(pos[:, ankle] - pos[0, ankle]).max() < 0.2 * demo_library.skeleton.scale()


@pytest.mark.parametrize("method", ["authoring", "similarity", "random", "features",
                                    pytest.param("two-level", marks=pytest.mark.xfail(
                                        strict=True, reason="its cross-fades carry a held foot far from where "
                                        "it lands; the clean-up raises the largest step from about 1.1 to 1.5"))])
def test_on_real_captures_the_clean_up_adds_no_snap_and_skates_less_than_the_library(shared_bvh_dir, tmp_path,
                                                                                     method):
    """Every method with two pins on the Perfume captures (each with a click track as its music):
    with the clean-up the dance's largest joint step between seams is no larger than without it
    (or than 1.1 times the sources'), and its feet skate less than the library's own dances and
    the source frames it plays."""
    from core.quality import dance_report
    from core.stitch import assemble
    lib, plan, p = perfume_dance(shared_bvh_dir, tmp_path, method)
    reports = {feet: dance_report(lib, plan, *assemble(lib, plan, feet=feet), p.song.grid.beats) for feet in (True, False)}
    held = reports[True]
    assert held["largest_step_ratio"] <= max(reports[False]["largest_step_ratio"], 1.1) + 1e-6
    assert held["foot_skating"] <= min(held["foot_skating_library"], held["foot_skating_sources"])
