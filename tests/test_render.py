"""The dancer's body as drawn (offscreen EGL on llvmpipe): capsule limbs, a head, planted feet
in the contact colour, a shadow on the ground, and a camera that frames a whole clip."""
import numpy as np
import pytest

from core.export.video import offscreen_context, release_offscreen
from core.motion.kinematics import joint_positions
from core.render.renderer import (BONE_COLOR, CONTACT_COLOR, FOOT_COLOR, HEAD_COLOR, Camera, DanceRenderer,
                                  body_roles, frame_camera)

SIZE = (320, 240)


def to_pixels(points: np.ndarray, camera: Camera, size=SIZE) -> np.ndarray:
    """[N, 2] pixel (column, row from the top) of world points [N, 3], by the camera's matrix."""
    clip = np.c_[points, np.ones(len(points))] @ camera.view_proj(size[0] / size[1]).T
    ndc = clip[:, :2] / clip[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * size[0], (1 - ndc[:, 1]) / 2 * size[1]]


@pytest.fixture(scope="module")
def drawn(demo_library):
    """A renderer on an offscreen framebuffer and a standing pose of the demo skeleton."""
    ctx = offscreen_context()
    fbo = ctx.simple_framebuffer(SIZE, components=3)
    fbo.use()
    motion = demo_library.dances[0].motion
    renderer = DanceRenderer(ctx, motion.skeleton)
    pose = joint_positions(motion.frames(0, 1))[0]

    def draw(contacts=None, camera=None, at=pose):
        camera = camera or renderer.default_camera(pose[:1])
        renderer.draw(at, camera, SIZE, contacts)
        image = np.frombuffer(fbo.read(components=3), np.uint8).reshape(SIZE[1], SIZE[0], 3)[::-1]
        return image.astype(int), camera
    yield motion.skeleton, pose, draw
    release_offscreen(ctx)


def colour_near(image, pixel, colour, radius=3) -> bool:
    """Whether a lit surface of ``colour`` shows within ``radius`` pixels: its chromaticity
    (shading scales brightness, not hue) and more light than the background has."""
    c, r = np.round(pixel).astype(int)
    patch = image[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1].reshape(-1, 3)
    chroma = patch / np.maximum(patch.sum(axis=1, keepdims=True), 1)
    target = np.array(colour) / np.sum(colour)
    return bool(((np.abs(chroma - target).max(axis=1) < 0.03) & (patch.sum(axis=1) > 200)).any())


def test_the_head_is_a_ball_in_the_head_colour(drawn):
    skeleton, pose, draw = drawn
    image, camera = draw()
    head = body_roles(skeleton)["head"]
    assert colour_near(image, to_pixels(pose[[head]], camera)[0], HEAD_COLOR)


def test_a_planted_foot_takes_the_contact_colour_and_a_lifted_one_does_not(drawn):
    skeleton, pose, draw = drawn
    roles = body_roles(skeleton)
    image, camera = draw(contacts=np.array([True, False]))
    left, right = to_pixels(pose[[roles["left_foot"], roles["right_foot"]]], camera)
    assert colour_near(image, left, CONTACT_COLOR) and not colour_near(image, left, FOOT_COLOR)
    assert colour_near(image, right, FOOT_COLOR) and not colour_near(image, right, CONTACT_COLOR)


def test_limbs_are_round_not_boxes(drawn):
    """A cylinder's shading varies across its width; a box's flat faces are one shade each."""
    skeleton, pose, draw = drawn
    roles = body_roles(skeleton)
    image, camera = draw()
    knee, hip = to_pixels(pose[[roles["left_knee"], roles["left_hip"]]], camera)
    c, r = np.round((knee + hip) / 2).astype(int)
    row = image[r, c - 12:c + 13]
    body = row[(np.abs(row - np.array(BONE_COLOR) * 255).sum(axis=1) < 250)]
    assert len(body) >= 3 and len({tuple(v) for v in body}) >= 3


def test_the_shadow_darkens_the_ground_under_the_dancer(drawn):
    skeleton, pose, draw = drawn
    image, camera = draw()
    ground = pose[0] * [1, 0, 1] + [0.3 * skeleton.scale(), 0, 0]  # beside the feet, under the arms
    c, r = np.round(to_pixels(ground[None], camera)[0]).astype(int)
    empty, _ = draw(camera=camera, at=pose + [4 * skeleton.scale(), 0, 0])  # the dancer walked off
    assert image[r - 2:r + 3, c - 2:c + 3].mean() < 0.9 * empty[r - 2:r + 3, c - 2:c + 3].mean()


@pytest.mark.parametrize("aspect", [0.75, 1.33, 2.5])
@pytest.mark.parametrize("yaw", [0.0, 30.0, 75.0])
def test_frame_camera_fits_a_whole_clip_snugly(demo_library, aspect, yaw):
    motion = demo_library.dances[1].motion
    positions = joint_positions(motion.frames(0, 120))
    camera = frame_camera(positions, aspect, yaw=yaw)
    size = (int(240 * aspect), 240)
    px = to_pixels(positions.reshape(-1, 3), camera, size)
    assert (px >= 0).all() and (px[:, 0] <= size[0]).all() and (px[:, 1] <= size[1]).all()  # nothing cut off
    ndc = np.abs(px / size * 2 - 1)
    assert ndc.max() == pytest.approx(1 / 1.1)  # the nearest camera that fits: one joint on the margin
