"""Playback on a real audio server: a JACK dummy server fixed at 44.1 kHz (``jackd -d dummy``),
the song resampled to it, the playhead on the audio clock, the device chosen from the Play menu."""
import os
import shutil
import subprocess
import time

import numpy as np
import pytest
import soundfile as sf
from PySide6.QtCore import Qt

JACK_RATE = 44100


@pytest.fixture
def jack_server():
    """A private JACK server on a dummy backend; PortAudio re-initialised to see it, and again after."""
    if shutil.which("jackd") is None:
        pytest.skip("jackd is not installed (scripts/setup.sh installs jackd2)")
    import sounddevice as sd
    name = f"choreo-test-{os.getpid()}"
    os.environ["JACK_DEFAULT_SERVER"] = name
    proc = subprocess.Popen(["jackd", "-n", name, "--no-realtime", "-d", "dummy", "-r", str(JACK_RATE), "-p", "512"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 15
        while True:
            sd._terminate()
            sd._initialize()
            if any(h["name"].startswith("JACK") and h["devices"] for h in sd.query_hostapis()):
                break
            if time.monotonic() > deadline or proc.poll() is not None:
                pytest.skip("the JACK dummy server did not start")
            time.sleep(0.3)
        yield name
    finally:
        sd._terminate()
        proc.terminate()
        proc.wait(timeout=10)
        os.environ.pop("JACK_DEFAULT_SERVER", None)
        sd._initialize()


@pytest.fixture
def stereo_song(tmp_path, demo_song_path):
    """The demo song as a 48 kHz stereo file: neither its rate nor its channels are the analysis ones."""
    from core.music.audio import load_audio, resample
    y = resample(load_audio(demo_song_path), 22050, 48000)
    path = tmp_path / "stereo48k.wav"
    sf.write(str(path), np.stack([y, 0.5 * y], axis=1), 48000)
    return path


def test_play_opens_the_stream_at_the_device_rate_in_stereo_and_the_playhead_follows(
        jack_server, stereo_song, qtbot, demo_library):
    from app.window import MainWindow
    from core.project import Project
    w = MainWindow(Project(song_path=str(stereo_song)))
    w.show()
    w.activateWindow()
    try:
        qtbot.waitUntil(lambda: w.ready and w.isActiveWindow(), timeout=60000)
        assert w.player.has_output and f"({JACK_RATE} Hz)" in w.audio_label.text()
        assert w.player.sr == JACK_RATE and w.player.samples.shape[1] == 2
        assert abs(w.player.duration - sf.info(str(stereo_song)).duration) < 1e-3
        qtbot.keyClick(w.focusWidget(), Qt.Key_Space)
        qtbot.wait(1500)
        assert w.player.playing and "no audio output" not in w.audio_label.text()
        t = w.player.position()
        assert 0.8 < t < 3.0  # the JACK clock ran: frames were pulled by the server
        qtbot.waitUntil(lambda: abs(w.timeline.playhead - w.player.position()) < 0.1)
        assert w.player._stream is not None and w.player._stream.samplerate == JACK_RATE
        qtbot.keyClick(w.focusWidget(), Qt.Key_Space)
        assert not w.player.playing
    finally:
        w.player.pause()
        w.undo.setClean()
        w.close()


def test_the_play_menu_lists_the_devices_and_shows_the_one_chosen(jack_server, window, qtbot):
    w = window
    import sounddevice as sd
    w.player.set_device(None)  # the window opened before the server: look again
    menu = w.device_menu
    menu.aboutToShow.emit()
    names = [a.text() for a in menu.actions()]
    assert names[0] == "System default" and any("JACK" in n and f"{JACK_RATE} Hz" in n for n in names)
    jack = next(a for a in menu.actions() if "JACK" in a.text())
    jack.trigger()
    device = sd.query_devices(w.player.device)
    assert w.audio_label.text() == f"audio: {device['name']} ({JACK_RATE} Hz)"
    menu.aboutToShow.emit()
    assert next(a for a in menu.actions() if "JACK" in a.text()).isChecked()
