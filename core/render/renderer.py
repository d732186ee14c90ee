"""A lit ground grid and the skeleton as shaded boxes, one instanced draw per frame.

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
    normal = normalize(mat3(model) * in_normal);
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
    float diffuse = max(dot(normalize(normal), -light_dir), 0.0);
    frag = vec4(color * (0.35 + 0.65 * diffuse), 1.0);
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

CLEAR_COLOR = (0.12, 0.13, 0.16)
BONE_COLOR = (0.95, 0.62, 0.25)
FLOOR_COLOR = (0.22, 0.24, 0.28)


def _cube() -> np.ndarray:
    """36 vertices (position, normal) of a unit cube spanning x, z in [-0.5, 0.5], y in [0, 1]."""
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            c = n * 0.5
            quad = [c - u / 2 - v / 2, c + u / 2 - v / 2, c + u / 2 + v / 2, c - u / 2 + v / 2]
            tri = [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
            if sign < 0:
                tri = tri[::-1]
            faces += [np.concatenate([p + [0, 0.5, 0], n]) for p in tri]
    return np.array(faces, dtype="f4")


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


def bone_matrices(positions: np.ndarray, pairs: np.ndarray, thickness: float) -> np.ndarray:
    """Model matrices [B, 4, 4] mapping the unit box onto each bone from parent to child."""
    a, b = positions[pairs[:, 0]], positions[pairs[:, 1]]
    axis = b - a
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    y = axis / np.maximum(length, 1e-9)
    helper = np.where(np.abs(y[:, [1]]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    x = np.cross(helper, y)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    z = np.cross(x, y)
    m = np.zeros((len(pairs), 4, 4))
    m[:, :3, 0] = x * thickness
    m[:, :3, 1] = y * length
    m[:, :3, 2] = z * thickness
    m[:, :3, 3] = a
    m[:, 3, 3] = 1
    return m


class DanceRenderer:
    """Draws one pose of a skeleton on the ground grid into the bound framebuffer."""

    def __init__(self, ctx, skeleton: Skeleton, max_bones: int = 256) -> None:
        self.ctx = ctx
        self.pairs = bone_pairs(skeleton)
        self.scale = skeleton.scale()
        self.prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self.grid_prog = ctx.program(vertex_shader=_GRID_VERTEX, fragment_shader=_GRID_FRAGMENT)
        self.cube = ctx.buffer(_cube().tobytes())
        self.instances = ctx.buffer(reserve=max(len(self.pairs), 1) * (16 + 3) * 4 + 16 * 4 * 4)
        self.vao = ctx.vertex_array(self.prog, [(self.cube, "3f 3f", "in_pos", "in_normal"),
                                                (self.instances, "4f 4f 4f 4f 3f/i", "m0", "m1", "m2", "m3", "in_color")])
        self.grid = ctx.buffer(self._grid_lines().tobytes())
        self.grid_vao = ctx.vertex_array(self.grid_prog, [(self.grid, "3f", "in_pos")])

    def _grid_lines(self, cells: int = 20) -> np.ndarray:
        step = self.scale * 0.25
        ext = cells * step
        ticks = np.arange(-cells, cells + 1) * step
        lines = [[(t, 0, -ext), (t, 0, ext)] for t in ticks] + [[(-ext, 0, t), (ext, 0, t)] for t in ticks]
        return np.array(lines, dtype="f4").reshape(-1, 3)

    def default_camera(self, positions: np.ndarray) -> Camera:
        target = positions.mean(axis=0) * [1, 0, 1] + [0, self.scale * 0.8, 0]
        return Camera(target=target, distance=self.scale * 3.6, pitch=10.0)

    def draw(self, positions: np.ndarray, camera: Camera, size: tuple[int, int]) -> None:
        """Draw joint positions [J, 3] seen by ``camera`` into a viewport of ``size`` pixels."""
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
        mats = bone_matrices(positions, self.pairs, self.scale * 0.045)
        colors = np.broadcast_to(BONE_COLOR, (len(mats), 3))
        data = np.concatenate([mats.transpose(0, 2, 1).reshape(len(mats), 16), colors], axis=1).astype("f4")
        self.instances.write(data.tobytes())
        self.prog["view_proj"].write(vp.T.tobytes())
        light = np.array([-0.4, -1.0, -0.6])
        self.prog["light_dir"].value = tuple(light / np.linalg.norm(light))
        self.vao.render(ctx.TRIANGLES, instances=len(mats))
