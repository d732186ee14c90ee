"""Song playback through sounddevice, whose clock drives the picture; a wall clock without a device."""
from __future__ import annotations

import threading
import time

import numpy as np


class Player:
    """Plays mono samples and tells the play position in seconds.

    With no audio output (no device, no PortAudio) it plays silently on a wall
    clock and ``message`` says so; that is a normal state, not an error.
    """

    def __init__(self) -> None:
        self.samples = np.zeros(0, np.float32)
        self.sr = 22050
        self._frame = 0  # audio clock, in samples
        self._lock = threading.Lock()
        self._stream = None
        self._wall_start: float | None = None
        self._wall_origin = 0.0
        self.playing = False
        self.loop: tuple[float, float] | None = None
        self.has_output, self.message = self._probe()

    @staticmethod
    def _probe() -> tuple[bool, str]:
        try:
            import sounddevice as sd
            device = sd.query_devices(kind="output")
            return True, f"audio: {device['name']}"
        except Exception as exc:  # OSError without PortAudio, PortAudioError without a device
            return False, f"no audio output ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); playing silently"

    def load(self, samples: np.ndarray, sr: int) -> None:
        self.stop()
        self.samples, self.sr = np.asarray(samples, np.float32), int(sr)

    @property
    def duration(self) -> float:
        return len(self.samples) / self.sr

    def position(self) -> float:
        if self.has_output:
            with self._lock:
                t = self._frame / self.sr
        elif self.playing and self._wall_start is not None:
            t = self._wall_origin + time.monotonic() - self._wall_start
        else:
            t = self._wall_origin
        if self.loop and self.playing and t >= self.loop[1]:
            self.seek(self.loop[0])
            return self.loop[0]
        if t >= self.duration and self.playing and not self.loop:
            self.pause()
            self.seek(self.duration)
        return min(t, self.duration)

    def seek(self, t: float) -> None:
        t = float(np.clip(t, 0, self.duration))
        with self._lock:
            self._frame = int(t * self.sr)
        self._wall_origin = t
        if self._wall_start is not None:
            self._wall_start = time.monotonic()

    def play(self) -> None:
        if self.playing:
            return
        self.playing = True
        if not self.has_output:
            self._wall_start = time.monotonic()
            return
        try:
            import sounddevice as sd
            self._stream = sd.OutputStream(samplerate=self.sr, channels=1, dtype="float32", callback=self._fill)
            self._stream.start()
        except Exception as exc:
            self.has_output, self.message = False, f"no audio output ({exc}); playing silently"
            self._wall_origin = self._frame / self.sr
            self._wall_start = time.monotonic()

    def _fill(self, out, frames, _time, _status) -> None:
        with self._lock:
            chunk = self.samples[self._frame:self._frame + frames]
            self._frame += frames
        out[:len(chunk), 0] = chunk
        out[len(chunk):, 0] = 0

    def pause(self) -> None:
        if not self.playing:
            return
        if not self.has_output and self._wall_start is not None:
            self._wall_origin = min(self._wall_origin + time.monotonic() - self._wall_start, self.duration)
        self.playing = False
        self._wall_start = None
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
            self._stream = None

    def stop(self) -> None:
        self.pause()
        self.seek(0.0)
