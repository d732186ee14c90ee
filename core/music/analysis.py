"""Song analysis: beats, bar grid, per-bar climax and RMS, cached by file content."""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import cache
from ..errors import AudioError
from ..fileio import not_a_file
from ..logs import logged_warnings
from .audio import SAMPLE_RATE, load_audio
from .beats import resolve_tracker, track_librosa, track_madmom
from .climax import bar_means, climax_curve, roughness
from .grid import BarGrid, make_grid, nearest_beat, strongest_phase
from .meter import MeterEstimate, detect_meter, rhythm_profiles

HOP = 512
ANALYSIS_VERSION = b"song-analysis-7"  # 7: the decoding warnings kept
SILENCE_RMS = 1e-4
# below this, the onset envelope hardly repeats at the beat period: the grid is a guess
# (white noise scores about 0.05, a click track 0.7, the demo and style songs about 0.9)
MIN_BEAT_PERIODICITY = 0.15
log = logging.getLogger("choreo")


@dataclass(frozen=True)
class SongFeatures:
    """What the grid and bar features are built from; independent of the meter.

    frame_times [F] s, rms [F], climax [F] (A'_s), beats [N] s, beat_accent [N]
    (rise of low-frequency energy, < 200 Hz, within two frames of each beat), duration s,
    beat_periodicity: the onset envelope's normalised autocorrelation at the beat period,
    tracker: which beat tracker made the beats, meter / meter_confidence: the detected
    beats per bar (3 or 4) and its confidence in [0, 1); warnings: what decoding the file
    warned about (kept with the cached analysis, said again each time it is used).
    With the madmom tracker, beat_accent is its downbeat probability at each beat.
    """

    frame_times: np.ndarray
    rms: np.ndarray
    climax: np.ndarray
    beats: np.ndarray
    beat_accent: np.ndarray
    duration: float
    beat_periodicity: float = 0.0
    tracker: str = "librosa"
    meter: int = 4
    meter_confidence: float = 0.0
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class SongAnalysis:
    """A song's grid and per-bar features: bar_climax [K] (mean A'_s), bar_rms [K]."""

    path: str
    features: SongFeatures
    grid: BarGrid
    bar_climax: np.ndarray
    bar_rms: np.ndarray

    @property
    def n_bars(self) -> int:
        return self.grid.n_bars

    def regrid(self, grid: BarGrid) -> "SongAnalysis":
        """The same song on another grid (a corrected meter, downbeat or tempo)."""
        return bar_analysis(self.path, self.features, grid)


def song_features(y: np.ndarray, sr: int, bpm_hint: float | None = None,
                  tracker: str | None = None) -> SongFeatures:
    """Frame features, beats and meter of samples ``y`` [n] at ``sr`` Hz.

    tracker : "madmom", "librosa" or "auto" (see ``core.music.beats.resolve_tracker``)
    """
    import librosa
    tracker = resolve_tracker(tracker)
    S = np.abs(librosa.stft(y, n_fft=2048, hop_length=HOP))
    rms = librosa.feature.rms(S=S, frame_length=2048)[0]
    frame_times = librosa.frames_to_time(np.arange(len(rms)), sr=sr, hop_length=HOP)
    duration = len(y) / sr
    if rms.max() < SILENCE_RMS:
        return SongFeatures(frame_times, rms, np.zeros_like(rms), np.array([]), np.array([]), duration, 0.0,
                            tracker)
    # librosa's default onset envelope (128 mel bands), which tracks real songs better than 64 bands
    mel = librosa.feature.melspectrogram(S=S ** 2, sr=sr, n_mels=128)
    log_mel = librosa.power_to_db(mel)
    flux = librosa.onset.onset_strength(S=log_mel, sr=sr)
    mel_freqs = librosa.mel_frequencies(n_mels=128, fmax=sr / 2)
    low_bands = mel_freqs < 200.0
    low_energy = np.sqrt(mel[low_bands].sum(axis=0))
    # linear, not log, energy rise: a loud kick must outweigh a soft one
    low_onset = np.maximum(np.diff(low_energy, prepend=low_energy[0]), 0)
    freqs = librosa.fft_frequencies(sr=sr, n_fft=2048)
    rough = roughness(S[1:], freqs[1:])
    n = min(len(rms), len(flux))
    climax = climax_curve(rms[:n], rough[:n], flux[:n], sr / HOP)
    if tracker == "madmom":
        track = track_madmom(y, sr, bpm_hint)
    else:
        track = track_librosa(flux, sr, HOP, bpm_hint)
    beat_frames = librosa.time_to_frames(track.beats, sr=sr, hop_length=HOP)
    beats = extend_beats(track.beats, frame_times[:n], rms[:n])
    all_frames = np.clip(librosa.time_to_frames(beats, sr=sr, hop_length=HOP), 0, n - 1)
    window = np.clip(all_frames[:, None] + np.arange(-2, 3), 0, len(low_onset) - 1)
    accent = low_onset[window].max(axis=1)
    if track.downbeat_activation is not None:
        # the learned downbeat probability where the tracker has it; extended beats keep the bass accent
        # scaled to it, so the phase is decided by the learned tracker wherever it ran
        head = int(np.searchsorted(beats, track.beats[0] - 1e-6)) if len(track.beats) else 0
        scale = track.downbeat_activation.max() / max(accent.max(), 1e-12)
        accent = accent * scale
        accent[head:head + len(track.beats)] = track.downbeat_activation
    band_onsets = np.stack([np.maximum(np.diff(log_mel[band], axis=1, prepend=log_mel[band][:, :1]), 0).mean(axis=0)
                            for band in (low_bands, (mel_freqs >= 200) & (mel_freqs < 2000), mel_freqs >= 2000)])
    if len(all_frames) > 2:
        meter = detect_meter(rhythm_profiles(band_onsets, all_frames), accent, track.meter)
    else:
        meter = MeterEstimate(track.meter or 4, 0.0, {})
    return SongFeatures(frame_times[:n], rms[:n], climax, beats, accent, duration,
                        beat_periodicity(flux, beat_frames), track.tracker, meter.beats_per_bar, meter.confidence)


def beat_periodicity(envelope: np.ndarray, beat_frames: np.ndarray) -> float:
    """Autocorrelation of the mean-free onset ``envelope`` [F] at the median beat period
    (best within two frames), divided by its value at lag 0: near 1 for a steady beat, near 0 for noise."""
    if len(beat_frames) < 3:
        return 0.0
    lag = int(round(np.median(np.diff(beat_frames))))
    x = envelope - envelope.mean()
    energy = float(x @ x)
    if energy <= 0 or lag >= len(x):
        return 0.0
    lags = range(max(1, lag - 2), min(len(x) - 1, lag + 2) + 1)
    return float(max(x[:-k] @ x[k:] for k in lags) / energy)


def extend_beats(beats: np.ndarray, frame_times: np.ndarray, rms: np.ndarray) -> np.ndarray:
    """Continue the beat grid at its period towards both ends while the music sounds.

    librosa drops weak beats at the edges, which would turn a song's first bar
    into a pickup; extrapolated beats are kept where the RMS is at least a tenth
    of its median.
    """
    if len(beats) < 2:
        return beats
    period = float(np.median(np.diff(beats)))
    level = 0.1 * np.median(rms)

    def sounding(t: float) -> bool:
        return bool(np.interp(t, frame_times, rms) >= level)

    head = []
    t = beats[0] - period
    while t >= -0.05 * period and sounding(max(t, 0.0)):
        head.append(max(t, 0.0))
        t -= period
    tail = []
    t = beats[-1] + period
    while t <= frame_times[-1] and sounding(t):
        tail.append(t)
        t += period
    return np.concatenate([head[::-1], beats, tail])


def bar_analysis(path: str, features: SongFeatures, grid: BarGrid) -> SongAnalysis:
    bars = grid.bars
    return SongAnalysis(path, features, grid,
                        bar_means(features.climax, features.frame_times, bars),
                        bar_means(features.rms, features.frame_times, bars))


def analyze_song(path: str | os.PathLike, beats_per_bar: int | None = None, first_downbeat: float | None = None,
                 bpm: float | None = None, use_cache: bool = True, tracker: str | None = None) -> SongAnalysis:
    """Analyse a song file.

    Parameters
    ----------
    beats_per_bar : the meter; None takes the detected one (3 or 4)
    first_downbeat : seconds; the beat nearest it starts bar 0. None estimates it:
        of the ``beats_per_bar`` beat phases, the one whose beats carry the most
        low-frequency (< 200 Hz) onset energy.
    bpm : a tempo hint for the beat tracker (to settle a tempo octave)
    tracker : the beat tracker, see ``core.music.beats.resolve_tracker``

    Raises AudioError for unreadable files, silence, or too few beats for one bar.
    """
    path = Path(path)
    why = not_a_file(path)
    if why:
        raise AudioError(f"{path}: {why}")
    tracker = resolve_tracker(tracker)
    key = cache.content_key(path, ANALYSIS_VERSION, repr(bpm).encode(), tracker.encode())
    stored = cache.load_arrays("songs", key) if use_cache else None
    if stored is not None:
        scalars = {k: float(stored.pop(k)) for k in ("duration", "beat_periodicity", "meter_confidence")}
        labels = {"tracker": str(stored.pop("tracker")), "meter": int(stored.pop("meter")),
                  "warnings": tuple(str(w) for w in stored.pop("warnings"))}
        features = SongFeatures(**stored, **scalars, **labels)
        for message in features.warnings:  # said when the file was decoded, and each time since
            log.warning("%s", message)
    else:
        with logged_warnings() as decoding:
            samples = load_audio(path)
        features = replace(song_features(samples, SAMPLE_RATE, bpm, tracker), warnings=tuple(decoding))
        if use_cache:
            arrays = {k: np.asarray(v) for k, v in features.__dict__.items() if k != "warnings"}
            cache.save_arrays("songs", key, {**arrays, "warnings": np.array(features.warnings, dtype=str)})
    if features.rms.max(initial=0) < SILENCE_RMS:
        raise AudioError(f"{path}: the song is silent, there are no beats to dance to")
    beats_per_bar = beats_per_bar or features.meter
    if len(features.beats) < beats_per_bar + 1:
        raise AudioError(f"{path}: found {len(features.beats)} beats, not enough for one bar of {beats_per_bar}")
    if features.beat_periodicity < MIN_BEAT_PERIODICITY:
        log.warning("%s: the beat grid is uncertain: the music hardly repeats at the beat period "
                    "(periodicity %.2f, below %.2f); check the tempo and the bars", path,
                    features.beat_periodicity, MIN_BEAT_PERIODICITY)
    if first_downbeat is None:
        phase = strongest_phase(features.beat_accent, beats_per_bar)
    else:
        phase = nearest_beat(features.beats, first_downbeat)
    try:
        grid = make_grid(features.beats, beats_per_bar, phase)
    except AudioError as exc:
        raise AudioError(f"{path}: {exc}") from None
    return bar_analysis(str(path), features, grid)
