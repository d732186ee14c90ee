"""Song decoding, beat grid and climax: known answers from click tracks."""
import mir_eval
import numpy as np
import pytest
import soundfile as sf

from conftest import SR, click_track
from core.errors import AudioError
from core.music.analysis import analyze_song
from core.music.audio import load_audio
from core.music.climax import bar_means, climax_curve
from core.music.grid import grid_from_tempo, make_grid


def test_click_track_at_120_bpm_has_beats_every_half_second(write_click):
    song = analyze_song(write_click(bpm=120.0, seconds=16.0))
    assert song.grid.tempo == pytest.approx(120.0, rel=0.01)
    assert np.median(np.diff(song.grid.beats)) == pytest.approx(0.5, abs=0.025)
    # beats land on the clicks (within two analysis frames)
    clicks = np.arange(0, 16, 0.5)
    assert np.abs(song.grid.beats[:, None] - clicks[None]).min(axis=1).max() < 0.05


def test_downbeat_is_the_accented_beat(write_click):
    song = analyze_song(write_click(bpm=100.0, seconds=20.0, pickup=1))
    first = song.grid.bars[0, 0]
    period = 0.6
    # with one pickup beat the accents fall on 0.6 s, 3.0 s, 5.4 s ...
    assert ((first - period) / (4 * period)) % 1 == pytest.approx(0, abs=0.03) or \
        ((first - period) / (4 * period)) % 1 == pytest.approx(1, abs=0.03)


def test_waltz_meter_makes_three_beat_bars(write_click):
    song = analyze_song(write_click(bpm=120.0, seconds=15.0, beats_per_bar=3), beats_per_bar=3)
    assert song.grid.beats_per_bar == 3
    assert np.allclose(np.diff(song.grid.bars, axis=1), 1.5, atol=0.06)
    first = song.grid.bars[0, 0]
    assert (first / 1.5) % 1 == pytest.approx(0, abs=0.04) or (first / 1.5) % 1 == pytest.approx(1, abs=0.04)


@pytest.mark.parametrize("bpm,meter", [(70, 4), (70, 3), (100, 3), (140, 4), (180, 3), (180, 4)])
def test_click_tracks_from_70_to_180_bpm_get_their_beats_meter_and_downbeat(write_click, bpm, meter):
    seconds = 8 * meter * 60 / bpm + 0.5  # eight bars
    song = analyze_song(write_click(bpm=bpm, seconds=seconds, beats_per_bar=meter))
    clicks = np.arange(0, seconds - 0.2, 60 / bpm)
    assert song.grid.beats_per_bar == meter == song.features.meter
    assert mir_eval.beat.f_measure(clicks, song.grid.beats) > 0.95  # within +-70 ms
    # the accented clicks start the bars
    assert np.mean(np.abs(song.grid.bars[:, 0, None] - clicks[None, ::meter]).min(axis=1) < 0.07) > 0.85


def test_a_given_meter_overrides_the_detected_one(write_click):
    song = analyze_song(write_click(bpm=120.0, seconds=12.0, beats_per_bar=3), beats_per_bar=4)
    assert song.grid.beats_per_bar == 4 and song.features.meter == 3


def test_first_downbeat_override_picks_the_nearest_beat(write_click):
    song = analyze_song(write_click(), first_downbeat=1.02)
    assert song.grid.bars[0, 0] == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("ext", ["flac", "ogg", "mp3"])
def test_compressed_formats_decode(tmp_path, ext):
    path = tmp_path / f"song.{ext}"
    y = click_track(seconds=4.0)
    sf.write(str(path), np.stack([y, y], axis=1), SR)
    out = load_audio(path)
    assert out.ndim == 1 and abs(len(out) / SR - 4.0) < 0.1


def test_other_sample_rates_are_resampled(tmp_path):
    path = tmp_path / "song.wav"
    sf.write(str(path), click_track(seconds=3.0, sr=48000), 48000)
    assert len(load_audio(path)) == pytest.approx(3.0 * SR, abs=2)


def test_silence_is_a_clear_error(tmp_path):
    path = tmp_path / "silence.wav"
    sf.write(str(path), np.zeros(SR * 5, dtype=np.float32), SR)
    with pytest.raises(AudioError, match="silent"):
        analyze_song(path)


def test_unreadable_audio_names_the_file(tmp_path):
    path = tmp_path / "broken.mp3"
    path.write_bytes(b"this is not audio" * 100)
    with pytest.raises(AudioError, match="broken.mp3"):
        analyze_song(path)


def test_song_shorter_than_a_bar_is_an_error(write_click):
    with pytest.raises(AudioError, match="bar"):
        analyze_song(write_click(seconds=1.2))


def test_louder_bars_have_higher_climax(tmp_path):
    y = click_track(seconds=24.0)
    y[: len(y) // 2] *= 0.1
    path = tmp_path / "crescendo.wav"
    sf.write(str(path), y, SR)
    song = analyze_song(path)
    half = song.n_bars // 2
    assert song.bar_climax[half + 1:].mean() > 2 * song.bar_climax[:half - 1].mean()
    assert song.bar_climax.max() <= 1.0 and song.bar_rms[half + 1:].mean() > song.bar_rms[:half - 1].mean()


def test_climax_is_normalised_to_its_maximum():
    rng = np.random.default_rng(0)
    c = climax_curve(rng.random(500), rng.random(500), rng.random(500), 43.0)
    assert c.max() == pytest.approx(1.0) and c.min() >= 0


def test_bar_means_average_within_each_bar():
    t = np.arange(100) / 10.0
    assert np.allclose(bar_means(t, t, np.array([[0.0, 1.0], [5.0, 6.0]])), [0.45, 5.45])


def test_grid_from_tempo_and_meter_change():
    g = grid_from_tempo(90.0, 16.0, 4)
    assert g.tempo == pytest.approx(90.0)
    assert np.allclose(g.bars[:, 1] - g.bars[:, 0], 4 * 60 / 90)
    assert g.with_meter(3).n_bars == (len(g.beats) - 1) // 3


def test_tempo_nudge_doubles_the_beats():
    g = make_grid(np.arange(0, 20, 1.0), 4, 0)
    assert g.scaled_tempo(2.0).tempo == pytest.approx(120.0)


def test_reopening_a_song_reads_the_cached_analysis(write_click, monkeypatch):
    import core.music.analysis as analysis
    path = write_click(seconds=8.0)
    first = analyze_song(path)
    monkeypatch.setattr(analysis, "song_features", lambda *a, **k: pytest.fail("analysed twice"))
    again = analyze_song(path)
    assert np.array_equal(again.grid.beats, first.grid.beats)
    assert np.allclose(again.bar_climax, first.bar_climax)
    assert (again.features.tracker, again.features.meter, again.features.meter_confidence) == \
        (first.features.tracker, first.features.meter, first.features.meter_confidence)


def test_roughness_counts_spectral_peaks_not_bins():
    import librosa
    from core.music.climax import roughness
    t = np.arange(SR) / SR
    freqs = librosa.fft_frequencies(sr=SR, n_fft=2048)

    def rough(*tones):
        y = sum(np.sin(2 * np.pi * f * t) for f in tones).astype(np.float32)
        S = np.abs(librosa.stft(y, n_fft=2048, hop_length=512))
        return float(np.median(roughness(S[1:], freqs[1:])))

    pure, beating, fifth = rough(440.0), rough(440.0, 470.0), rough(440.0, 660.0)
    assert pure < 1e-6 * beating  # one tone: no pair at all
    assert fifth < 0.05 * beating  # a consonant interval is far smoother than a 30 Hz beating pair
