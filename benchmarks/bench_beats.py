"""Beat grid accuracy per song and tracker: F-measure, CMLt, tempo, meter, downbeats, time per minute.

    python benchmarks/bench_beats.py [--folder DIR [--only-folder]] [--quick]

Songs: the rendered set of ``resources/rhythm.py`` (every style, 70-180 bpm,
3/4 and 4/4, loose timing), and with ``--folder`` every audio file of DIR that
has a ``<name>.beats`` file beside it: one beat per line, its time in seconds,
optionally followed by its position in the bar (1 = downbeat), the format of the
common beat-tracking data sets. That is how real recordings are measured.

Figures (mir_eval, +-70 ms): F-measure, CMLt (correct metrical level, total),
the median tempo, the detected meter and its confidence (the true meter from
the score, or from the positions column), tempo Acc1 / Acc2 (within 4 %; Acc2
also at x2, /2, x3, /3), downbeat accuracy (the share of bar
starts within 70 ms of a true downbeat) and the analysis time per minute of
audio. Printed as a table, then as JSON with the means per tracker and the peak RSS.
"""
from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import mir_eval
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.music.analysis import song_features  # noqa: E402
from core.music.audio import SAMPLE_RATE, load_audio  # noqa: E402
from core.music.beats import load_madmom  # noqa: E402
from core.music.grid import make_grid, strongest_phase  # noqa: E402
from resources.rhythm import SR, song_set  # noqa: E402

AUDIO = (".wav", ".flac", ".ogg", ".mp3")


def annotated_folder(folder: Path) -> list[dict]:
    """Songs of ``folder`` with a ``.beats`` annotation: name, samples, beats, downbeats, meter."""
    out = []
    for audio in sorted(p for p in folder.iterdir() if p.suffix.lower() in AUDIO):
        ann = audio.with_suffix(".beats")
        if not ann.is_file():
            continue
        rows = np.atleast_2d(np.loadtxt(ann))
        beats = rows[:, 0]
        if rows.shape[1] > 1:
            positions = rows[:, 1].astype(int)
            downbeats, meter = beats[positions == 1], int(positions.max())
        else:
            downbeats, meter = None, None
        out.append({"name": audio.stem, "samples": load_audio(audio), "sr": SAMPLE_RATE, "beats": beats,
                    "downbeats": downbeats, "meter": meter})
    return out


def rendered(quick: bool) -> list[dict]:
    songs = song_set(n_bars=12 if quick else 24)
    return [{"name": s.name, "samples": s.samples, "sr": SR, "beats": s.beats, "downbeats": s.downbeats,
             "meter": s.beats_per_bar} for s in songs]


def tempo_correct(true_bpm: float, bpm: float, ratios: tuple[float, ...]) -> bool:
    """Within 4 % of ``true_bpm`` times one of ``ratios`` (Acc1: 1 only; Acc2: octaves and thirds too)."""
    return any(abs(bpm - r * true_bpm) <= 0.04 * r * true_bpm for r in ratios)


def measure(song: dict, tracker: str) -> dict:
    start = time.perf_counter()
    f = song_features(song["samples"], song["sr"], tracker=tracker)
    seconds = time.perf_counter() - start
    ref, est = mir_eval.beat.trim_beats(song["beats"]), mir_eval.beat.trim_beats(f.beats)
    true_bpm = 60 / float(np.median(np.diff(song["beats"])))
    bpm = 60 / float(np.median(np.diff(f.beats))) if len(f.beats) > 1 else 0.0
    row = {"song": song["name"], "tracker": tracker, "F": mir_eval.beat.f_measure(ref, est),
           "CMLt": mir_eval.beat.continuity(ref, est)[1],
           "true_bpm": true_bpm, "bpm": bpm,
           "tempo_acc1": tempo_correct(true_bpm, bpm, (1.0,)),
           "tempo_acc2": tempo_correct(true_bpm, bpm, (1.0, 2.0, 0.5, 3.0, 1 / 3)),
           "true_meter": song["meter"], "meter": f.meter, "meter_confidence": f.meter_confidence,
           "s_per_audio_min": seconds / (len(song["samples"]) / song["sr"] / 60)}
    if song["downbeats"] is not None and len(f.beats) > f.meter:
        grid = make_grid(f.beats, f.meter, strongest_phase(f.beat_accent, f.meter))
        starts = grid.bars[:, 0]
        inside = starts[(starts >= song["beats"][0] - 0.07) & (starts <= song["beats"][-1] + 0.07)]
        hits = np.min(np.abs(inside[:, None] - song["downbeats"][None]), axis=1) < 0.07
        row["downbeat_accuracy"] = float(hits.mean()) if len(hits) else 0.0
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, help="audio files with .beats annotations (real recordings)")
    ap.add_argument("--quick", action="store_true", help="12 bars per rendered song instead of 24")
    ap.add_argument("--only-folder", action="store_true", help="leave the rendered songs out")
    args = ap.parse_args()
    songs = ([] if args.only_folder else rendered(args.quick)) + (annotated_folder(args.folder) if args.folder else [])
    trackers = ["librosa"] + (["madmom"] if load_madmom() is not None else [])
    rows = [measure(s, t) for t in trackers for s in songs]
    print(f"{'song':18s} {'tracker':8s} {'F':>5s} {'CMLt':>5s} {'bpm':>11s} {'meter':>10s} {'downbeat':>8s} "
          f"{'s/min':>6s}")
    for r in rows:
        meter = f"{r['true_meter'] or '?'}->{r['meter']} {r['meter_confidence']:.2f}"
        down = f"{r['downbeat_accuracy']:.2f}" if "downbeat_accuracy" in r else "-"
        print(f"{r['song']:18s} {r['tracker']:8s} {r['F']:5.2f} {r['CMLt']:5.2f} "
              f"{r['true_bpm']:5.0f}->{r['bpm']:<5.0f} {meter:>10s} {down:>8s} {r['s_per_audio_min']:6.2f}")
    summary = {}
    for t in trackers:
        mine = [r for r in rows if r["tracker"] == t]
        known = [r for r in mine if r["true_meter"]]
        summary[t] = {"songs": len(mine), "mean_F": round(float(np.mean([r["F"] for r in mine])), 3),
                      "mean_CMLt": round(float(np.mean([r["CMLt"] for r in mine])), 3),
                      "tempo_acc1": f"{sum(r['tempo_acc1'] for r in mine)}/{len(mine)}",
                      "tempo_acc2": f"{sum(r['tempo_acc2'] for r in mine)}/{len(mine)}",
                      "meter_correct": f"{sum(r['meter'] == r['true_meter'] for r in known)}/{len(known)}",
                      "mean_downbeat_accuracy": round(float(np.mean([r.get("downbeat_accuracy", np.nan)
                                                                     for r in mine])), 3),
                      "s_per_audio_min": round(float(np.mean([r["s_per_audio_min"] for r in mine])), 2)}
    summary["process_peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
