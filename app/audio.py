"""Song playback through sounddevice, whose clock drives the picture; a wall clock without a device."""
from __future__ import annotations

import threading
import time

import numpy as np

from core.music.audio import resample


def output_devices() -> list[dict]:
    """The output devices PortAudio sees (each a sounddevice device dict with its ``index``);
    empty without PortAudio or without a device."""
    try:
        import sounddevice as sd
        hostapis = sd.query_hostapis()
        return [dict(d, hostapi_name=hostapis[d["hostapi"]]["name"]) for d in sd.query_devices()
                if d["max_output_channels"] > 0]
    except Exception:  # OSError without PortAudio
        return []


class Player:
    """Plays a song's samples [n, channels] and tells the play position in seconds.

    The stream opens at the output device's own rate (a JACK server or a sound card
    fixed at 44.1 or 48 kHz refuses others), with the song resampled to it once, in
    stereo when both have two channels. With no audio output (no device, no PortAudio)
    it plays silently on a wall clock and ``message`` says so; that is a normal state.
    """

    def __init__(self, device: int | None = None) -> None:
        self.source = (np.zeros((0, 1), np.float32), 22050)  # as decoded: samples, rate
        self.samples = self.source[0]
        self.sr = 22050  # the rate of ``samples``: the device's when there is one
        self._frame = 0  # audio clock, in samples
        self._lock = threading.Lock()
        self._stream = None
        self._wall_start: float | None = None
        self._wall_origin = 0.0
        self.playing = False
        self.loop: tuple[float, float] | None = None
        self.device: int | None = None
        self.set_device(device)

    def set_device(self, device: int | None) -> None:
        """Play through ``device`` (a PortAudio index; None: the default output)."""
        t = self.position() if self.samples.size else 0.0
        was_playing = self.playing
        self.pause()
        self.device = device
        self.has_output, self.message, self.device_info = self._probe(device)
        self._prepare()
        self.seek(t)
        if was_playing:
            self.play()

    @staticmethod
    def _probe(device: int | None) -> tuple[bool, str, dict | None]:
        try:
            import sounddevice as sd
            info = sd.query_devices(device, kind="output") if device is None else sd.query_devices(device)
            if info["max_output_channels"] < 1:
                raise ValueError(f"{info['name']} has no output channels")
            return True, f"audio: {info['name']} ({info['default_samplerate']:.0f} Hz)", info
        except Exception as exc:  # OSError without PortAudio, PortAudioError without a device
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return False, f"no audio output ({reason}); playing silently", None

    def load(self, samples: np.ndarray, sr: int) -> None:
        """A new song: samples [n] or [n, channels] at ``sr`` Hz (``converted`` ones are not
        resampled again)."""
        self.stop()
        samples = np.asarray(samples, np.float32)
        self.source = (samples[:, None] if samples.ndim == 1 else samples, int(sr))
        self._prepare()

    def converted(self, samples: np.ndarray, sr: int) -> tuple[np.ndarray, int]:
        """Samples [n, channels] at ``sr`` as the current device plays them: its rate, at most
        its channels (a pure function of the device, so a worker thread can run it)."""
        data = np.asarray(samples, np.float32)
        data = data.reshape(len(data), -1) if data.ndim == 1 else data
        if self.device_info is None or not len(data):
            return data, int(sr)
        rate = int(round(self.device_info["default_samplerate"]))
        channels = min(data.shape[1], int(self.device_info["max_output_channels"]))
        data = data[:, :channels] if channels > 1 else data.mean(axis=1, keepdims=True)
        return resample(data, sr, rate), rate

    def _prepare(self) -> None:
        data, sr = self.converted(*self.source)
        with self._lock:
            self.samples, self.sr = np.ascontiguousarray(data, np.float32), sr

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
            self._stream = sd.OutputStream(samplerate=self.sr, channels=self.samples.shape[1], dtype="float32",
                                           device=self.device, callback=self._fill)
            self._stream.start()
        except Exception as exc:
            self.has_output, self.message = False, f"no audio output ({exc}); playing silently"
            self._wall_origin = self._frame / self.sr
            self._wall_start = time.monotonic()

    def _fill(self, out, frames, _time, _status) -> None:
        with self._lock:
            chunk = self.samples[self._frame:self._frame + frames]
            self._frame += frames
        out[:len(chunk)] = chunk
        out[len(chunk):] = 0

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
