"""Beat trackers: which one runs, and both on songs whose beats are known by construction."""
import mir_eval
import numpy as np
import pytest

from core.errors import AudioError
from core.music import beats as beats_module
from core.music.analysis import song_features
from core.music.beats import resolve_tracker
from resources.rhythm import SR, render_song

HAS_MADMOM = beats_module.load_madmom() is not None
needs_madmom = pytest.mark.skipif(not HAS_MADMOM, reason="the 'beats' extra (madmom) is not installed")


def tracked(style, bpm, meter, n_bars, tracker):
    """A loosely played rendered song, its features by ``tracker``, and (F-measure, CMLt) of their beats."""
    song = render_song(style, bpm, meter, n_bars=n_bars, seed=bpm, drift=0.02, jitter=0.008)
    features = song_features(song.samples, SR, tracker=tracker)
    ref, est = mir_eval.beat.trim_beats(song.beats), mir_eval.beat.trim_beats(features.beats)
    return song, features, (mir_eval.beat.f_measure(ref, est), mir_eval.beat.continuity(ref, est)[1])


def test_an_unknown_tracker_is_a_clear_error():
    with pytest.raises(AudioError, match="unknown beat tracker 'beatroot'"):
        resolve_tracker("beatroot")


def test_without_madmom_auto_falls_back_to_librosa_and_madmom_names_the_extra(monkeypatch):
    monkeypatch.setattr(beats_module, "load_madmom", lambda: None)
    assert resolve_tracker("auto") == "librosa"
    with pytest.raises(AudioError, match=r"choreo-studio\[beats\]"):
        resolve_tracker("madmom")


def test_the_environment_variable_chooses_the_tracker(monkeypatch):
    monkeypatch.setenv("CHOREO_BEAT_TRACKER", "librosa")
    assert resolve_tracker() == "librosa"


# 70-180 bpm, 3/4 and 4/4, played loosely (tempo wave and timing jitter)
SONGS = [("rock", 132, 4), ("rock", 170, 4), ("waltz", 84, 3), ("waltz", 180, 3), ("funk", 104, 4),
         ("funk", 118, 3), ("metal", 140, 3), ("click", 70, 4)]


@pytest.mark.parametrize("style,bpm,meter", SONGS, ids=[f"{s}-{b}-{m}" for s, b, m in SONGS])
def test_librosa_finds_the_beats_and_the_meter_of_rendered_songs(style, bpm, meter):
    _, features, (f, cmlt) = tracked(style, bpm, meter, 16, "librosa")
    assert f > 0.95 and cmlt > 0.9
    assert features.tracker == "librosa" and features.meter == meter and features.meter_confidence > 0.5


@needs_madmom
def test_madmom_loads_through_the_version_shim():
    assert resolve_tracker("auto") == "madmom"
    assert beats_module.load_madmom().__version__


MADMOM_SONGS = [("ballad", 72, 4), ("waltz", 180, 3), ("funk", 118, 3)]


@needs_madmom
@pytest.mark.parametrize("style,bpm,meter", MADMOM_SONGS, ids=[f"{s}-{b}-{m}" for s, b, m in MADMOM_SONGS])
def test_madmom_finds_beats_downbeats_and_meter_of_rendered_songs(style, bpm, meter):
    song, features, (f, cmlt) = tracked(style, bpm, meter, 12, "madmom")
    assert f > 0.95 and cmlt > 0.9
    assert features.tracker == "madmom" and features.meter == meter
    # the downbeat activation is highest on the score's downbeats
    on_downbeat = np.min(np.abs(features.beats[:, None] - song.downbeats[None]), axis=1) < 0.07
    assert features.beat_accent[on_downbeat].mean() > 2 * features.beat_accent[~on_downbeat].mean()


@needs_madmom
def test_a_bpm_hint_narrows_madmom_to_that_tempo():
    song = render_song("rock", 96, 4, n_bars=12, seed=5, drift=0.02, jitter=0.008)
    features = song_features(song.samples, SR, bpm_hint=96.0, tracker="madmom")
    assert 60 / np.median(np.diff(features.beats)) == pytest.approx(96, rel=0.03)
