"""A QOpenGLWidget that draws a dance with core.render (moderngl on Qt's GL context)."""
from __future__ import annotations

import time
from typing import Callable

import numpy as np
from PySide6.QtCore import QPointF, Qt
from PySide6.QtOpenGLWidgets import QOpenGLWidget

from core.render import Camera, DanceRenderer, contact_flags, frame_camera


class DanceView(QOpenGLWidget):
    """Shows joint positions [T, J, 3] at the time ``clock()`` returns.

    ``interactive``: orbit (left drag), pan (right or middle drag), zoom (wheel);
    the camera follows the dancer until the user pans. Otherwise (a preview) the camera
    frames the clip's bounding box. Without a clock the dance loops.
    """

    def __init__(self, parent=None, interactive: bool = True) -> None:
        super().__init__(parent)
        self.interactive = interactive
        self.ctx = None
        self.renderer: DanceRenderer | None = None
        self.skeleton = None
        self.positions: np.ndarray | None = None
        self.contacts: np.ndarray | None = None
        self.fps = 30.0
        self.clock: Callable[[], float] | None = None
        self.camera: Camera | None = None
        self.follow = True
        self._framed_aspect: float | None = None
        self._pan = np.zeros(3)
        self._last: QPointF | None = None
        self._t0 = time.monotonic()
        self._drawn: int | None = None  # the frame on screen

    def set_dance(self, skeleton, positions: np.ndarray | None, fps: float) -> None:
        if skeleton is not self.skeleton:
            self.renderer = None
        self.skeleton, self.positions, self.fps = skeleton, positions, float(fps)
        self.contacts = None if positions is None else contact_flags(skeleton, positions, fps)
        if not self.interactive:
            self.camera = None  # framed again on the new clip
        self._t0 = time.monotonic()
        self.update()

    def initializeGL(self) -> None:
        import moderngl
        self.ctx = moderngl.create_context()

    def current_frame(self) -> int:
        if self.positions is None:
            return 0
        n = len(self.positions)
        if self.clock is None:
            return int((time.monotonic() - self._t0) * self.fps) % n
        return int(np.clip(self.clock() * self.fps, 0, n - 1))

    def tick(self) -> None:
        """Repaint when the frame to show has changed: a paused or hidden view costs nothing
        (with software OpenGL a repaint per timer tick kept both cores busy)."""
        if self.isVisible() and self.positions is not None and self.current_frame() != self._drawn:
            self.update()

    def paintGL(self) -> None:
        if self.ctx is None:
            return
        fbo = self.ctx.detect_framebuffer(self.defaultFramebufferObject())
        fbo.use()
        size = (int(self.width() * self.devicePixelRatio()), int(self.height() * self.devicePixelRatio()))
        if self.positions is None or self.skeleton is None:
            from core.render.renderer import CLEAR_COLOR
            self.ctx.clear(*CLEAR_COLOR, 1.0)
            return
        if self.renderer is None:
            self.renderer = DanceRenderer(self.ctx, self.skeleton)
        frame = self._drawn = self.current_frame()
        pose = self.positions[frame]
        if not self.interactive:
            aspect = size[0] / max(size[1], 1)
            if self.camera is None or self._framed_aspect != aspect:  # framed again when resized
                self.camera, self._framed_aspect = frame_camera(self.positions, aspect), aspect
        else:
            if self.camera is None:
                self.camera = self.renderer.default_camera(pose[:1])
            if self.follow:
                self.camera.target = self.renderer.default_camera(pose[:1]).target + self._pan
        self.renderer.draw(pose, self.camera, size, None if self.contacts is None else self.contacts[frame])

    # -- camera controls ---------------------------------------------------------------------------
    def mousePressEvent(self, event) -> None:
        self._last = event.position()
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event) -> None:
        if not self.interactive or self._last is None or self.camera is None:
            return
        d = event.position() - self._last
        self._last = event.position()
        if event.buttons() & Qt.LeftButton:
            self.camera.yaw -= d.x() * 0.4
            self.camera.pitch = float(np.clip(self.camera.pitch + d.y() * 0.3, -5, 85))
        elif event.buttons() & (Qt.RightButton | Qt.MiddleButton):
            yaw = np.radians(self.camera.yaw)
            right = np.array([np.cos(yaw), 0, -np.sin(yaw)])
            k = self.camera.distance * 0.002
            self._pan += -right * d.x() * k + np.array([0, 1.0, 0]) * d.y() * k
            if not self.follow:
                self.camera.target = self.camera.target - right * d.x() * k + np.array([0, d.y() * k, 0])
        self.update()

    def wheelEvent(self, event) -> None:
        if self.interactive and self.camera is not None:
            self.camera.distance *= 0.999 ** event.angleDelta().y()
            self.update()

    def reset_camera(self) -> None:
        self.camera, self._pan = None, np.zeros(3)
        self.update()
