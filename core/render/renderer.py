"""A lit ground grid and the dancer as a capsule body (limbs, head, planted feet, soft shadow),
two instanced draws per frame.

The renderer draws into whatever framebuffer is bound on the context it is given:
a QOpenGLWidget's, or an offscreen one from ``moderngl.create_standalone_context(backend="egl")``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion.skeleton import Skeleton

_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec4 m0; in vec4 m1; in vec4 m2; in vec4 m3;
in vec3 in_color;
out vec3 normal;
out vec3 color;
void main() {
    mat4 model = mat4(m0, m1, m2, m3);
    gl_Position = view_proj * model * vec4(in_pos, 1.0);
    // the inverse transpose keeps normals right under the limbs' non-uniform scale
    normal = normalize(transpose(inverse(mat3(model))) * in_normal);
    color = in_color;
}
"""
_FRAGMENT = """
#version 330
uniform vec3 light_dir;
in vec3 normal;
in vec3 color;
out vec4 frag;
void main() {
    vec3 n = normalize(normal);
    float diffuse = max(dot(n, -light_dir), 0.0);
    float sky = 0.5 + 0.5 * n.y;  // hemisphere ambient: lit from above, darker underneath
    frag = vec4(color * (0.25 + 0.2 * sky + 0.6 * diffuse), 1.0);
}
"""
_GRID_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_pos;
void main() { gl_Position = view_proj * vec4(in_pos, 1.0); }
"""
_GRID_FRAGMENT = """
#version 330
uniform vec3 grid_color;
out vec4 frag;
void main() { frag = vec4(grid_color, 1.0); }
"""
_SHADOW_VERTEX = """
#version 330
uniform mat4 view_proj;
uniform vec3 centre;
uniform float radius;
in vec2 in_uv;
out vec2 uv;
void main() {
    uv = in_uv;
    gl_Position = view_proj * vec4(centre + radius * vec3(in_uv.x, 0.0, in_uv.y), 1.0);
}
"""
_SHADOW_FRAGMENT = """
#version 330
in vec2 uv;
out vec4 frag;
void main() {
    float r2 = dot(uv, uv);
    float a = r2 < 1.0 ? 0.55 * (1.0 - r2) * (1.0 - r2) : 0.0;  // soft edge, darkest under the body
    frag = vec4(0.0, 0.0, 0.0, a);
}
"""

CLEAR_COLOR = (0.12, 0.13, 0.16)
BONE_COLOR = (0.95, 0.62, 0.25)
HEAD_COLOR = (0.98, 0.78, 0.55)
FOOT_COLOR = (0.88, 0.88, 0.9)  # a lifted foot: light shoes
CONTACT_COLOR = (0.35, 0.85, 0.45)  # a planted foot
FLOOR_COLOR = (0.22, 0.24, 0.28)
LIMB_RADIUS = 0.035  # of the skeleton's scale
TRUNK_RADIUS = 0.07
HEAD_RADIUS = 0.08


def _cylinder(sides: int = 16) -> np.ndarray:
    """Vertices (position, normal) [6 * sides, 6] of an open unit cylinder: radius 1, y in [0, 1]."""
    angle = np.linspace(0, 2 * np.pi, sides + 1)
    ring = np.stack([np.cos(angle), np.zeros_like(angle), np.sin(angle)], axis=1)
    up = ring + [0, 1, 0]
    quads = [(ring[i], ring[i + 1], up[i + 1], ring[i], up[i + 1], up[i]) for i in range(sides)]
    vertices = np.array(quads).reshape(-1, 3)
    normals = vertices * [1, 0, 1]
    return np.concatenate([vertices, normals], axis=1).astype("f4")


def _sphere(rings: int = 8, sides: int = 14) -> np.ndarray:
    """Vertices (position, normal) of a unit sphere as triangles (a UV sphere)."""
    theta = np.linspace(0, np.pi, rings + 1)[:, None]
    phi = np.linspace(0, 2 * np.pi, sides + 1)[None, :]
    grid = np.stack([np.sin(theta) * np.cos(phi), np.cos(theta) * np.ones_like(phi),
                     np.sin(theta) * np.sin(phi)], axis=-1)
    a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]
    vertices = np.stack([a, c, b, a, d, c], axis=2).reshape(-1, 3)
    return np.concatenate([vertices, vertices], axis=1).astype("f4")


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / np.tan(np.radians(fov_y) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1
    return m


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


@dataclass
class Camera:
    """An orbit camera around ``target``: yaw and pitch in degrees, distance in scene units."""

    target: np.ndarray
    distance: float
    yaw: float = 30.0
    pitch: float = 15.0
    fov: float = 40.0

    def eye(self) -> np.ndarray:
        y, p = np.radians(self.yaw), np.radians(self.pitch)
        return self.target + self.distance * np.array([np.cos(p) * np.sin(y), np.sin(p), np.cos(p) * np.cos(y)])

    def view_proj(self, aspect: float) -> np.ndarray:
        return perspective(self.fov, aspect, self.distance * 0.02, self.distance * 20) @ look_at(self.eye(), self.target)


def bone_pairs(sk: Skeleton) -> np.ndarray:
    """[B, 2] (parent, child) joint pairs, skipping zero-length bones."""
    pairs = [(int(sk.parents[j]), j) for j in range(1, sk.n_joints)
             if np.linalg.norm(sk.offsets[j]) > 1e-6 * sk.scale()]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def limb_matrices(positions: np.ndarray, pairs: np.ndarray, radius) -> np.ndarray:
    """Model matrices [B, 4, 4] mapping the unit cylinder onto each bone from parent to child;
    ``radius``: one for all, or [B]."""
    a, b = positions[pairs[:, 0]], positions[pairs[:, 1]]
    axis = b - a
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    y = axis / np.maximum(length, 1e-9)
    helper = np.where(np.abs(y[:, [1]]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    x = np.cross(helper, y)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    z = np.cross(x, y)
    radius = np.broadcast_to(np.asarray(radius, float), (len(pairs),))[:, None]
    m = np.zeros((len(pairs), 4, 4))
    m[:, :3, 0] = x * radius
    m[:, :3, 1] = y * length
    m[:, :3, 2] = z * radius
    m[:, :3, 3] = a
    m[:, 3, 3] = 1
    return m


def ball_matrices(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Model matrices [N, 4, 4] of unit spheres scaled to ``radii`` [N] at ``centres`` [N, 3]."""
    m = np.zeros((len(centres), 4, 4))
    m[:, [0, 1, 2], [0, 1, 2]] = np.asarray(radii)[:, None]
    m[:, :3, 3] = centres
    m[:, 3, 3] = 1
    return m


def frame_camera(positions: np.ndarray, aspect: float, margin: float = 1.1, fov: float = 40.0,
                 yaw: float = 30.0, pitch: float = 10.0) -> Camera:
    """The closest camera (at ``yaw``, ``pitch``, aimed at the centre of their bounding box) that
    sees every joint position [..., J, 3] of a clip within the frame shrunk by ``margin``.

    A point at ``rel`` from the target projects inside when its offsets across the view, over
    its depth ``d - rel . dir``, stay under tan(fov / 2) (times the aspect sideways); the
    smallest such d is the largest of the points' lower bounds.
    """
    points = positions.reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    camera = Camera(target=(low + high) / 2, distance=1.0, yaw=yaw, pitch=pitch, fov=fov)
    direction = camera.eye() - camera.target
    right = np.cross([0.0, 1.0, 0.0], direction)
    right /= np.linalg.norm(right)
    up = np.cross(direction, right)
    rel = points - camera.target
    half = np.tan(np.radians(fov) / 2) / margin
    needed = rel @ direction + np.maximum(np.abs(rel @ right) / (half * aspect), np.abs(rel @ up) / half)
    camera.distance = float(max(needed.max(), 1e-6))
    return camera


def body_roles(sk: Skeleton) -> dict[str, int] | None:
    """The joints the body drawing needs (head, feet, toes), or None for a non-humanoid tree."""
    from ..errors import BVHError
    from ..motion.roles import find_roles
    try:
        return find_roles(sk)
    except BVHError:
        return None


def contact_flags(sk: Skeleton, positions: np.ndarray, fps: float) -> np.ndarray | None:
    """[T, 2] foot contacts (left, right) of joint positions [T, J, 3], for colouring the feet."""
    from ..motion.feet import foot_contacts
    roles = body_roles(sk)
    if roles is None or len(positions) < 2:
        return None
    return foot_contacts(positions, roles, fps, sk.scale())


class DanceRenderer:
    """Draws one pose on the ground grid into the bound framebuffer: capsule limbs (cylinders with
    a ball at every joint), a head, feet coloured while they are planted and a soft shadow."""

    def __init__(self, ctx, skeleton: Skeleton) -> None:
        self.ctx = ctx
        self.pairs = bone_pairs(skeleton)
        self.scale = skeleton.scale()
        self.joints = np.unique(self.pairs) if len(self.pairs) else np.zeros(0, int)
        roles = body_roles(skeleton)
        self.head = roles["head"] if roles else None
        self.feet = np.array([[roles[f"{s}_foot"], roles[f"{s}_toe"]] for s in ("left", "right")]) if roles else None
        self.radius = self.scale * LIMB_RADIUS
        # the spine from pelvis to chest is drawn thicker, so the figure reads as a body
        trunk = set()
        if roles:
            j = roles["chest"]
            while j != roles["pelvis"] and j >= 0:
                trunk.add(j)
                j = int(skeleton.parents[j])
        self.limb_radii = np.where(np.isin(self.pairs[:, 1], list(trunk)), TRUNK_RADIUS, LIMB_RADIUS) * self.scale
        self.prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self.grid_prog = ctx.program(vertex_shader=_GRID_VERTEX, fragment_shader=_GRID_FRAGMENT)
        self.shadow_prog = ctx.program(vertex_shader=_SHADOW_VERTEX, fragment_shader=_SHADOW_FRAGMENT)
        n_instances = max(len(self.pairs), 1)
        self.limb_instances = ctx.buffer(reserve=n_instances * 19 * 4)
        self.ball_instances = ctx.buffer(reserve=(len(self.joints) + 1) * 19 * 4)
        layout = "4f 4f 4f 4f 3f/i", "m0", "m1", "m2", "m3", "in_color"
        self.limb_vao = ctx.vertex_array(self.prog, [(ctx.buffer(_cylinder().tobytes()), "3f 3f", "in_pos", "in_normal"),
                                                     (self.limb_instances, *layout)])
        self.ball_vao = ctx.vertex_array(self.prog, [(ctx.buffer(_sphere().tobytes()), "3f 3f", "in_pos", "in_normal"),
                                                     (self.ball_instances, *layout)])
        self.grid = ctx.buffer(self._grid_lines().tobytes())
        self.grid_vao = ctx.vertex_array(self.grid_prog, [(self.grid, "3f", "in_pos")])
        quad = np.array([[-1, -1], [1, -1], [1, 1], [-1, -1], [1, 1], [-1, 1]], dtype="f4")
        self.shadow_vao = ctx.vertex_array(self.shadow_prog, [(ctx.buffer(quad.tobytes()), "2f", "in_uv")])

    def _grid_lines(self, cells: int = 20) -> np.ndarray:
        step = self.scale * 0.25
        ext = cells * step
        ticks = np.arange(-cells, cells + 1) * step
        lines = [[(t, 0, -ext), (t, 0, ext)] for t in ticks] + [[(-ext, 0, t), (ext, 0, t)] for t in ticks]
        return np.array(lines, dtype="f4").reshape(-1, 3)

    def default_camera(self, positions: np.ndarray) -> Camera:
        target = positions.mean(axis=0) * [1, 0, 1] + [0, self.scale * 0.8, 0]
        return Camera(target=target, distance=self.scale * 3.6, pitch=10.0)

    def _instances(self, mats: np.ndarray, colors: np.ndarray) -> bytes:
        return np.concatenate([mats.transpose(0, 2, 1).reshape(len(mats), 16), colors], axis=1).astype("f4").tobytes()

    def draw(self, positions: np.ndarray, camera: Camera, size: tuple[int, int],
             contacts: np.ndarray | None = None) -> None:
        """Draw joint positions [J, 3] seen by ``camera`` into a viewport of ``size`` pixels;
        ``contacts`` [2] (left, right foot planted) colours the feet."""
        ctx = self.ctx
        ctx.viewport = (0, 0, size[0], size[1])
        ctx.clear(*CLEAR_COLOR, 1.0, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        vp = camera.view_proj(size[0] / max(size[1], 1)).astype("f4")
        # the ground grid follows the dancer so it never runs out
        origin = np.round(camera.target / (self.scale * 0.25)) * self.scale * 0.25 * [1, 0, 1]
        shift = np.eye(4)
        shift[:3, 3] = origin
        self.grid_prog["view_proj"].write((vp @ shift).T.astype("f4").tobytes())
        self.grid_prog["grid_color"].value = FLOOR_COLOR
        self.grid_vao.render(ctx.LINES)
        self._shadow(positions, vp)

        light = np.array([-0.4, -1.0, -0.6])
        self.prog["view_proj"].write(vp.T.tobytes())
        self.prog["light_dir"].value = tuple(light / np.linalg.norm(light))
        mats = limb_matrices(positions, self.pairs, self.limb_radii)
        self.limb_instances.write(self._instances(mats, np.broadcast_to(BONE_COLOR, (len(mats), 3))))
        self.limb_vao.render(ctx.TRIANGLES, instances=len(mats))
        # each joint's ball as thick as the thickest bone ending there: capsules without seams
        radii = np.zeros(len(self.joints))
        for column in (0, 1):
            np.maximum.at(radii, np.searchsorted(self.joints, self.pairs[:, column]), self.limb_radii)
        colors = np.tile(BONE_COLOR, (len(self.joints), 1))
        if self.head is not None:
            radii[self.joints == self.head] = self.scale * HEAD_RADIUS
            colors[self.joints == self.head] = HEAD_COLOR
        if self.feet is not None:
            for side, planted in enumerate(np.zeros(2, bool) if contacts is None else contacts):
                foot = np.isin(self.joints, self.feet[side])
                radii[foot] = self.radius * 1.3
                colors[foot] = CONTACT_COLOR if planted else FOOT_COLOR
        self.ball_instances.write(self._instances(ball_matrices(positions[self.joints], radii), colors))
        self.ball_vao.render(ctx.TRIANGLES, instances=len(self.joints))

    def _shadow(self, positions: np.ndarray, vp: np.ndarray) -> None:
        """A soft dark disc on the ground under the body, drawn over the grid without depth."""
        ctx = self.ctx
        spread = positions[:, [0, 2]]
        centre = spread.mean(axis=0)
        radius = max(float(np.linalg.norm(spread - centre, axis=1).max()), 0.15 * self.scale) * 1.2
        self.shadow_prog["view_proj"].write(vp.T.tobytes())
        self.shadow_prog["centre"].value = (float(centre[0]), 0.002 * self.scale, float(centre[1]))
        self.shadow_prog["radius"].value = radius
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
        ctx.disable(ctx.DEPTH_TEST)
        self.shadow_vao.render(ctx.TRIANGLES)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND)
