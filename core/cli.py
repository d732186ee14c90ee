"""The ``choreo`` command line: library, analyze, search, generate, demo."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .errors import ChoreoError


def _progress(fraction: float, message: str) -> None:
    if sys.stderr.isatty():
        bar = "#" * int(30 * fraction)
        sys.stderr.write(f"\r[{bar:<30}] {fraction * 100:5.1f}% {message[:40]:<40}")
        if fraction >= 1:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _load_lib(path: str | None):
    from .library import load_library
    if path is None:
        from resources.demo import demo_library_path
        path = demo_library_path(progress=_progress)
    p = Path(path)
    if p.is_dir():
        from .library import build_library
        return build_library(p, progress=_progress)
    return load_library(p)


def _emit(args, data: dict, text: str) -> None:
    print(json.dumps(data, indent=2) if getattr(args, "json", False) else text)


def cmd_library_build(args) -> None:
    from .library import build_library, save_library
    lib = build_library(args.dir, bpm=args.bpm, mirror=args.mirror, beats_per_bar=args.beats_per_bar,
                        progress=_progress)
    save_library(args.out, lib)
    print(f"{args.out}: {len(lib)} segments from {len(lib.dances)} dances")


def cmd_library_info(args) -> None:
    lib = _load_lib(args.lib)
    data = {"source": lib.source, "fps": lib.fps, "segments_count": len(lib),
            "skeleton": {"joints": lib.skeleton.names, "reference": lib.dances[0].name,
                         "roles": {k: lib.skeleton.names[v] for k, v in lib.roles.items()}},
            "dances": [{"name": d.name, "frames": d.motion.n_frames, "tempo": round(d.grid.tempo, 2),
                        "beats_per_bar": d.grid.beats_per_bar, "has_music": d.has_music, "mirrored": d.mirrored}
                       for d in lib.dances],
            "segments": [{"id": s.id, "dance": lib.dances[s.dance].name, "bar": s.bar,
                          "duration": round(s.duration, 4), "intensity": round(float(w), 4)}
                         for s, w in zip(lib.segments, lib.features.intensity)]}
    lines = [f"library {lib.source}: {len(lib)} segments, {len(lib.dances)} dances, {lib.fps:g} fps",
             f"skeleton: {lib.skeleton.n_joints} joints (reference: {lib.dances[0].name})"]
    lines += [f"  {d['name']}: {d['frames']} frames, {d['tempo']} bpm" for d in data["dances"]]
    lines += [f"  {s['id']}  bar {s['bar']}  {s['duration']:.3f} s" for s in data["segments"]]
    _emit(args, data, "\n".join(lines))


def _song(args):
    from .music.analysis import analyze_song
    return analyze_song(args.song, beats_per_bar=args.beats_per_bar, bpm=getattr(args, "bpm", None))


def cmd_analyze(args) -> None:
    song = _song(args)
    g = song.grid
    data = {"song": str(args.song), "duration": song.features.duration, "tempo": g.tempo,
            "beats_per_bar": g.beats_per_bar, "beats": g.beats.tolist(), "first_downbeat": float(g.beats[g.first_downbeat]),
            "bars": [{"index": k, "start": float(a), "end": float(b), "climax": float(c), "rms": float(r)}
                     for k, ((a, b), c, r) in enumerate(zip(g.bars, song.bar_climax, song.bar_rms))]}
    text = [f"{args.song}: {song.features.duration:.2f} s, {g.tempo:.1f} bpm, {g.beats_per_bar}/4, "
            f"{len(g.beats)} beats, {g.n_bars} bars"]
    text += [f"  bar {b['index']:3d}  {b['start']:7.2f}-{b['end']:7.2f} s  climax {b['climax']:.3f}" for b in data["bars"]]
    _emit(args, data, "\n".join(text))


def _filler(args, song, lib):
    from .fill import Filler
    bars = song.grid.bars
    filler = Filler(lib, song.bar_climax, bars[:, 1] - bars[:, 0], beta=args.beta)
    if getattr(args, "seed", None):
        # exact ties are broken by a perturbation far below any real cost difference
        filler.node += np.random.default_rng(args.seed).random(filler.node.shape).astype(np.float32) * 1e-6
    return filler


def cmd_search(args) -> None:
    from .search import relevance, search_round
    song, lib = _song(args), _load_lib(args.library)
    if not 0 <= args.bar < song.n_bars:
        raise ChoreoError(f"bar {args.bar}: the song has bars 0-{song.n_bars - 1}")
    from .fill import fits_stretch, stretch_factors
    bar = song.grid.bars[args.bar]
    fits = fits_stretch(stretch_factors([bar[1] - bar[0]], lib.features.duration))[0]
    result = search_round(lib, relevance(song.bar_rms, args.bar, lib), [lib.index(i) for i in args.shown],
                          [lib.index(i) for i in args.like], args.round, args.count, args.rho, fits)
    data = {"bar": args.bar, "round": result.round, "tau": result.tau, "diversity": result.diversity,
            "candidates": [{"id": lib.segments[m].id, "score": s} for m, s in zip(result.candidates, result.scores)]}
    text = [f"bar {args.bar}, round {result.round} (tau {result.tau:.3f}), diversity {result.diversity:.3f}"]
    text += [f"  {c['id']}  score {c['score']:.3f}" for c in data["candidates"]]
    _emit(args, data, "\n".join(text))


def _parse_pins(pins: list[str], lib) -> dict[int, int]:
    out = {}
    for p in pins:
        bar, sep, seg = p.partition("=")
        if not sep or not bar.strip().isdigit():
            raise ChoreoError(f"--pin {p}: expected BAR=SEGMENT_ID, e.g. 3=dance:12")
        out[int(bar)] = lib.index(seg.strip())
    return out


def cmd_generate(args) -> None:
    from .fileio import atomic_write_text
    from .motion.bvh import write_bvh
    from .stitch import assemble
    song, lib = _song(args), _load_lib(args.library)
    filler = _filler(args, song, lib)
    plan = filler.solve(_parse_pins(args.pin, lib))
    bars = song.grid.bars
    dance, seams = assemble(lib, plan.segments, bars, fps=args.fps, duration=song.features.duration)
    notes = write_bvh(args.out, dance)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    if args.plan_json:
        data = plan.to_json(bars)
        data.update({"song": str(args.song), "library": lib.source, "tempo": song.grid.tempo})
        atomic_write_text(args.plan_json, json.dumps(data, indent=2) + "\n")
    pinned = sum(p.pinned for p in plan.placements)
    print(f"{args.out}: {song.n_bars} bars ({pinned} pinned), {dance.n_frames} frames at {dance.fps:g} fps, "
          f"total cost {plan.total_cost:.4f}")
    from .quality import evaluate
    print(_metrics_text(evaluate(dance, lib.roles, song.grid.beats, seams)))


def _metrics_text(metrics: dict) -> str:
    return "\n".join(f"  {k.replace('_', ' ')}: {v:.4f}" if isinstance(v, float) else f"  {k.replace('_', ' ')}: {v}"
                     for k, v in metrics.items())


def cmd_evaluate(args) -> None:
    from .motion.bvh import read_bvh
    from .motion.kinematics import drop_static_root
    from .motion.roles import find_roles
    from .quality import evaluate
    motion = drop_static_root(read_bvh(args.dance))
    roles = find_roles(motion.skeleton)
    from .music.analysis import analyze_song
    song = analyze_song(args.audio, beats_per_bar=args.beats_per_bar)
    seams = None
    if args.plan:
        try:
            bars = json.loads(Path(args.plan).read_text())["bars"]
            seams = np.ceil(np.array([b["start"] for b in bars[1:]]) * motion.fps - 1e-9).astype(int)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ChoreoError(f"{args.plan}: not a plan JSON ({exc})") from None
    metrics = evaluate(motion, roles, song.grid.beats, seams)
    _emit(args, metrics, f"{args.dance} against {args.audio}:\n" + _metrics_text(metrics))


def cmd_render(args) -> None:
    from .export.video import export_video
    from .motion.bvh import read_bvh
    from .motion.kinematics import drop_static_root
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ChoreoError(f"--size {args.size}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if args.audio and not Path(args.audio).is_file():
        raise ChoreoError(f"{args.audio}: no such file")
    motion = drop_static_root(read_bvh(args.dance))
    export_video(motion, args.out, args.audio, (w, h), args.fps, args.camera,
                 progress=lambda f: _progress(f, "rendering"))
    from .export.video import frame_count
    print(f"{args.out}: {frame_count(motion.duration, args.fps)} frames at {args.fps:g} fps, {w}x{h}")


def cmd_demo(args) -> None:
    from resources.demo import demo_song
    out = Path(args.out)
    args.song, args.library, args.pin, args.beta, args.seed = demo_song(), None, [], 0.5, 0
    args.beats_per_bar, args.fps, args.plan_json, args.bpm = 4, None, str(out.with_suffix(".plan.json")), None
    cmd_generate(args)


def build_parser() -> argparse.ArgumentParser:
    from .fill import DEFAULT_BETA
    from .search import DEFAULT_COUNT, DEFAULT_RHO
    p = argparse.ArgumentParser(prog="choreo", description="Choreograph a dance to a song from a motion library.")
    sub = p.add_subparsers(dest="command", required=True)

    lib = sub.add_parser("library", help="build or inspect a motion library").add_subparsers(dest="action", required=True)
    b = lib.add_parser("build", help="import a folder of BVH dances")
    b.add_argument("dir")
    b.add_argument("--out", required=True)
    b.add_argument("--bpm", type=float, help="tempo for dances without music or JSON bpm")
    b.add_argument("--mirror", action="store_true", help="add a left-right mirrored copy of every dance")
    b.add_argument("--beats-per-bar", type=int, default=4)
    b.set_defaults(fn=cmd_library_build)
    i = lib.add_parser("info", help="dances, skeleton and segments of a library")
    i.add_argument("lib")
    i.add_argument("--json", action="store_true")
    i.set_defaults(fn=cmd_library_info)

    def song_args(q):
        q.add_argument("song")
        q.add_argument("--beats-per-bar", type=int, default=4)
        q.add_argument("--bpm", type=float, help="tempo hint for the beat tracker")

    a = sub.add_parser("analyze", help="tempo, beats, bars and per-bar climax of a song")
    song_args(a)
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_analyze)

    s = sub.add_parser("search", help="one relevance-feedback round for a bar")
    song_args(s)
    s.add_argument("--library")
    s.add_argument("--bar", type=int, required=True)
    s.add_argument("--like", nargs="*", default=[])
    s.add_argument("--shown", nargs="*", default=[])
    s.add_argument("--round", type=int, default=0)
    s.add_argument("--count", type=int, default=DEFAULT_COUNT)
    s.add_argument("--rho", type=float, default=DEFAULT_RHO)
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_search)

    g = sub.add_parser("generate", help="fill every bar and write the dance as BVH")
    song_args(g)
    g.add_argument("--library", help="a library file or folder (default: the built-in demo)")
    g.add_argument("--out", required=True)
    g.add_argument("--pin", nargs="*", default=[], metavar="BAR=ID")
    g.add_argument("--beta", type=float, default=DEFAULT_BETA)
    g.add_argument("--seed", type=int, default=0, help="breaks exact cost ties")
    g.add_argument("--fps", type=float, help="frame rate of the BVH (default: the library's)")
    g.add_argument("--plan-json")
    g.set_defaults(fn=cmd_generate)

    e = sub.add_parser("evaluate", help="beat, seam and foot-skating metrics of a dance")
    e.add_argument("dance")
    e.add_argument("--audio", required=True)
    e.add_argument("--beats-per-bar", type=int, default=4)
    e.add_argument("--plan", help="the plan JSON of the dance, to measure its seams")
    e.add_argument("--json", action="store_true")
    e.set_defaults(fn=cmd_evaluate)

    r = sub.add_parser("render", help="render a dance to an MP4 video with its song")
    r.add_argument("dance")
    r.add_argument("--audio")
    r.add_argument("--out", required=True)
    r.add_argument("--size", default="1280x720")
    r.add_argument("--fps", type=float, default=30.0)
    r.add_argument("--camera", choices=["follow", "fixed"], default="follow")
    r.set_defaults(fn=cmd_render)

    d = sub.add_parser("demo", help="make a dance from the built-in demo song and library")
    d.add_argument("--out", default="out/demo_dance.bvh")
    d.set_defaults(fn=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.fn(args)
    except ChoreoError as exc:
        print(f"choreo: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"choreo: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
