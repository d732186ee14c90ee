"""The ``choreo`` command line: library, analyze, methods, search, generate, train, evaluate, render, demo.

``search`` and ``generate`` go through the same ``Project`` document as the studio.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np

from . import checks
from .errors import ChoreoError


def _progress(fraction: float, message: str) -> None:
    if sys.stderr.isatty():
        bar = "#" * int(30 * fraction)
        sys.stderr.write(f"\r[{bar:<30}] {fraction * 100:5.1f}% {message[:60]:<60}")
        if fraction >= 1:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _load_lib(path: str | None):
    from .library import open_library
    if path is None:
        from resources.demo import demo_library_path
        path = demo_library_path(progress=_progress)
    return _warn_skipped(open_library(path, progress=_progress))


def _warn_skipped(lib):
    """One ``choreo: warning:`` line per dance file the import left out, and why."""
    for _, why in lib.skipped:
        print(f"choreo: warning: skipped {why}", file=sys.stderr)
    return lib


def _emit(args, data: dict, text: str) -> None:
    print(json.dumps(data, indent=2) if getattr(args, "json", False) else text)


def cmd_library_build(args) -> None:
    from .library import build_library, save_library
    lib = _warn_skipped(build_library(args.dir, bpm=args.bpm, mirror=args.mirror, beats_per_bar=args.beats_per_bar,
                                      progress=_progress, strict=args.strict))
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
    if args.features:
        from .motion.perceptual import MOTION_NAMES
        from .music.features import TZ_NAMES
        f = lib.features
        for row, music, motion in zip(data["segments"], f.music, f.motion):
            row["music_features"] = {k: (None if np.isnan(v) else round(float(v), 5)) for k, v in zip(TZ_NAMES, music)}
            row["motion_features"] = {k: round(float(v), 5) for k, v in zip(MOTION_NAMES, motion)}
        lines.append(f"features: {len(TZ_NAMES)} music and {len(MOTION_NAMES)} motion features per segment (--json)")
    if args.correlations:
        from .methods.features import library_correlations
        from .motion.perceptual import MOTION_NAMES
        from .music.features import TZ_NAMES
        f = lib.features
        corr = library_correlations(lib, args.min_r)
        has = ~np.isnan(f.music).any(axis=1)

        def rows(table, x, y):
            out = []
            for g, m, r in table:
                g, m = int(g), int(m)
                slope = r * y[:, m].std() / max(x[:, g].std(), 1e-12)
                out.append({"music": TZ_NAMES[g], "motion": MOTION_NAMES[m], "r": round(float(r), 4),
                            "slope": float(slope), "intercept": float(y[:, m].mean() - slope * x[:, g].mean())})
            return out
        data["correlations"] = {"min_r": args.min_r, "level": rows(corr.level, f.music[has], f.motion[has]),
                                "change": rows(corr.change, f.music[has], f.motion[has])}
        lines.append(f"correlations: {len(corr.level)} feature pairs and {len(corr.change)} change pairs "
                     f"with |r| >= {args.min_r}")
        lines += [f"  {c['music']} ~ {c['motion']}: r {c['r']:+.3f}" for c in data["correlations"]["level"]]
    _emit(args, data, "\n".join(lines))


def _song(args):
    from .music.analysis import analyze_song
    return analyze_song(args.song, beats_per_bar=args.beats_per_bar, bpm=getattr(args, "bpm", None))


def cmd_analyze(args) -> None:
    song = _song(args)
    g = song.grid
    f = song.features
    data = {"song": str(args.song), "duration": f.duration, "tempo": g.tempo, "tracker": f.tracker,
            "beats_per_bar": g.beats_per_bar, "detected_meter": {"beats_per_bar": f.meter,
                                                                 "confidence": f.meter_confidence},
            "beats": g.beats.tolist(), "first_downbeat": float(g.beats[g.first_downbeat]),
            "bars": [{"index": k, "start": float(a), "end": float(b), "climax": float(c), "rms": float(r)}
                     for k, ((a, b), c, r) in enumerate(zip(g.bars, song.bar_climax, song.bar_rms))]}
    text = [f"{args.song}: {f.duration:.2f} s, {g.tempo:.1f} bpm, {g.beats_per_bar} beats per bar "
            f"(detected {f.meter}, confidence {f.meter_confidence:.2f}), {len(g.beats)} beats, {g.n_bars} bars, "
            f"beats by {f.tracker}"]
    text += [f"  bar {b['index']:3d}  {b['start']:7.2f}-{b['end']:7.2f} s  climax {b['climax']:.3f}" for b in data["bars"]]
    if args.novelty:
        from .music.features import frame_rate, normaliser, song_frame_features
        from .music.novelty import novelty
        frames = song_frame_features(args.song)
        mean, std = normaliser(frames)
        nov = novelty((frames - mean) / std, frame_rate())
        data["novelty"] = nov.to_json(0.0, song.features.duration)
        text.append("novelty boundaries: " + " ".join(f"{b:.2f}" for b in nov.boundaries))
    _emit(args, data, "\n".join(text))


def _project(args):
    """The document behind ``search`` and ``generate``, as the studio would hold it."""
    from .library import tag_mask
    from .methods import parse_params
    from .project import Project
    lib = _load_lib(args.library)
    params = parse_params(args.method, args.param)
    if getattr(args, "beta", None) is not None:
        params = {**params, **parse_params(args.method, [f"beta={args.beta}"])}
    if getattr(args, "seed", None) is not None and any(p == "seed" for p in _param_names(args.method)):
        params.setdefault("seed", args.seed)
    tags = _parse_pairs(args.tag, "--tag", "KEY=VALUE, e.g. genre=waltz")
    if tags:
        tag_mask(lib, tags)
    project = Project(song_path=str(args.song), library_path=args.library, beats_per_bar=args.beats_per_bar,
                      bpm=args.bpm, method=args.method, method_parameters={args.method: params}, tags=tags)
    project.library = lib
    return project


def _param_names(method: str) -> list[str]:
    from .methods import method_class
    return [p.name for p in method_class(method).PARAMETERS]


def _parse_pairs(items: list[str], flag: str, expected: str) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ChoreoError(f"{flag} {item}: expected {expected}")
        out[key.strip()] = value.strip()
    return out


def cmd_search(args) -> None:
    project = _project(args)
    song, lib = project.song, project.library
    if not 0 <= args.bar < song.n_bars:
        raise ChoreoError(f"bar {args.bar}: the song has bars 0-{song.n_bars - 1}")
    project.rho, project.count = args.rho, args.count
    project.likes = {args.bar: list(args.like)}
    project.feedback = {args.bar: {"round": args.round, "shown": list(args.shown)}}
    for i in args.like + args.shown:
        lib.index(i)
    result = project.search(args.bar)
    data = {"bar": args.bar, "method": args.method, "round": result.round, "tau": result.tau,
            "diversity": result.diversity,
            "candidates": [{"id": lib.segments[m].id, "score": s} for m, s in zip(result.candidates, result.scores)]}
    text = [f"bar {args.bar}, round {result.round} (tau {result.tau:.3f}), diversity {result.diversity:.3f}"]
    text += [f"  {c['id']}  score {c['score']:.3f}" for c in data["candidates"]]
    _emit(args, data, "\n".join(text))


def _parse_pins(pins: list[str], lib) -> dict[int, str]:
    out = {}
    for p in pins:
        bar, sep, seg = p.partition("=")
        if not sep or not bar.strip().isdigit():
            raise ChoreoError(f"--pin {p}: expected BAR=SEGMENT_ID, e.g. 3=dance:12")
        lib.index(seg.strip())
        out[int(bar)] = seg.strip()
    return out


def cmd_generate(args) -> None:
    from .fileio import atomic_write_text
    from .motion.bvh import write_bvh
    from .plan import cost_text
    project = _project(args)
    song, lib = project.song, project.library
    pins = _parse_pins(args.pin, lib)
    for q in pins:
        if not 0 <= q < song.n_bars:
            raise ChoreoError(f"--pin {q}=...: the song has bars 0-{song.n_bars - 1}")
    project.pins = pins
    plan = project.generate(progress=_progress)
    dance, seams = project.dance(fps=args.fps)
    notes = write_bvh(args.out, dance)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    if args.plan_json:
        data = plan.to_json()
        data.update({"song": str(args.song), "library": lib.source, "tempo": song.grid.tempo})
        atomic_write_text(args.plan_json, json.dumps(data, indent=2) + "\n")
    pinned = sum(p.pinned for p in plan.placements)
    print(f"{args.out}: method {plan.method}, {song.n_bars} bars, {len(plan.placements)} placements "
          f"({pinned} pinned), {dance.n_frames} frames at {dance.fps:g} fps{cost_text(plan, 4)}")
    print(_metrics_text(project.quality_report(args.fps)))


def cmd_train(args) -> None:
    import time
    from .methods.two_level.method import torch_missing
    reason = torch_missing()
    if reason:
        raise ChoreoError(f"method two-level {reason}")
    from .methods.two_level.vocabulary import library_models, model_path, save_models
    lib = _load_lib(args.lib)
    from .generation import with_time_left
    cached = model_path(lib, args.epochs, args.autoencoder_epochs).is_file() and not args.retrain
    start = time.monotonic()
    models = library_models(lib, args.epochs, with_time_left(_progress), args.retrain, args.autoencoder_epochs)
    if args.out:
        save_models(Path(args.out), models)
    loss = f", final loss {models['loss'][-1]:.4g}" if models["loss"] else ""
    print(f"two-level models for {len(lib.dances)} dances: "
          + ("from the cache" if cached else f"trained in {time.monotonic() - start:.1f} s") + loss
          + (f"; saved to {args.out}" if args.out else ""))


def cmd_methods(args) -> None:
    from .methods import describe_methods
    methods = describe_methods()
    lines = []
    for m in methods:
        lines.append(f"{m['name']}: {m['title']}" + (f" (unavailable: {m['unavailable']})" if m["unavailable"] else ""))
        lines.append(f"    {m['summary']}")
        lines += [f"    {p['name']} = {p['default']!r}  {p['help']}" for p in m["parameters"]]
    _emit(args, {"methods": methods}, "\n".join(lines))


def _metrics_text(metrics: dict) -> str:
    lines = []
    for k, v in metrics.items():
        if k == "worst_moments":
            lines.append("  worst moments (time, joint, step over its sources' largest):")
            lines += [f"    {m['time']:8.3f} s  {m['joint']}  {m['ratio']:.3f}" for m in v]
        else:
            lines.append(f"  {k.replace('_', ' ')}: {v:.4f}" if isinstance(v, float) else f"  {k.replace('_', ' ')}: {v}")
    return "\n".join(lines)


def _evaluated_plan(args, motion) -> tuple[object, object, np.ndarray]:
    """The plan of ``--plan``, its library (``--library`` or the plan's own) and the dance's
    seams (frames), or (None, None, seams) for a plan JSON of bar starts alone."""
    from .plan import Plan
    try:
        data = json.loads(Path(args.plan).read_text())
    except (OSError, ValueError) as exc:
        raise ChoreoError(f"{args.plan}: not a plan JSON ({exc})") from None
    plan = None
    if isinstance(data, dict) and "placements" not in data and isinstance(data.get("bars"), list):
        starts = [b.get("start") if isinstance(b, dict) else None for b in data["bars"]]
    else:
        plan = Plan.from_json(data, str(args.plan))
        starts = [p.start for p in plan.placements]
    if not all(isinstance(t, (int, float)) for t in starts):
        raise ChoreoError(f"{args.plan}: every bar needs a numeric 'start'")
    seams = np.ceil(np.array(starts[1:], float) * motion.fps - 1e-9).astype(int)
    source = args.library or (data.get("library") if plan is not None else None)
    if plan is None or not source:
        if args.library:
            raise ChoreoError(f"{args.plan}: has no placements to compare with the library's dances")
        return None, None, seams
    if not args.library and not Path(str(source)).exists():
        raise ChoreoError(f"{args.plan}: its library '{source}' is not there; give one with --library")
    lib = _load_lib(str(source))
    if list(lib.skeleton.names) != list(motion.skeleton.names):
        theirs = set(lib.skeleton.names)
        odd = next((n for n in motion.skeleton.names if n not in theirs), motion.skeleton.names[0])
        raise ChoreoError(f"{args.dance}: its skeleton is not the library's ({source}; joint '{odd}'); "
                          "evaluate a dance generated from that library")
    for i, p in enumerate(plan.placements):
        try:
            lib.dance_index(p.dance, p.mirrored)
        except ChoreoError as exc:
            raise ChoreoError(f"{args.plan}: placement {i}: {exc} ({source})") from None
    return plan, lib, seams


def cmd_evaluate(args) -> None:
    from .motion.bvh import read_bvh
    from .motion.kinematics import drop_static_root
    from .motion.roles import find_roles
    from .quality import dance_report, evaluate
    motion = drop_static_root(read_bvh(args.dance))
    from .music.analysis import analyze_song
    song = analyze_song(args.audio, beats_per_bar=args.beats_per_bar)
    plan, lib, seams = _evaluated_plan(args, motion) if args.plan else (None, None, None)
    if args.library and not args.plan:
        raise ChoreoError("--library needs --plan: the plan says which source frames the dance plays")
    if plan is not None:
        metrics = dance_report(lib, plan, motion, seams, song.grid.beats)
    else:
        metrics = evaluate(motion, find_roles(motion.skeleton), song.grid.beats, seams)
    _emit(args, metrics, f"{args.dance} against {args.audio}:\n" + _metrics_text(metrics))


def cmd_render(args) -> None:
    from .export.video import export_video
    from .motion.bvh import read_bvh
    from .motion.kinematics import drop_static_root
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ChoreoError(f"--size {args.size}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise ChoreoError(f"--size {args.size}: width and height must be within 16x16..7680x4320")
    from .fileio import not_a_file
    if args.audio and not_a_file(args.audio):
        raise ChoreoError(f"{args.audio}: {not_a_file(args.audio)}")
    motion = drop_static_root(read_bvh(args.dance))
    export_video(motion, args.out, args.audio, (w, h), args.fps, args.camera,
                 progress=lambda f: _progress(f, "rendering"))
    from .export.video import frame_count
    print(f"{args.out}: {frame_count(motion.duration, args.fps)} frames at {args.fps:g} fps, {w}x{h}")


def cmd_demo(args) -> None:
    from resources.demo import demo_song
    if args.prepare:
        # what the studio's first launch needs, into the cache: the library with its joins,
        # the song's analysis and the librosa/numba functions compiled (they cache on disk),
        # the studio's own compiled loops among them (a few seconds the first time)
        from . import kernels
        from .project import Project
        kernels.load_in_background()
        _load_lib(None)
        Project(song_path=str(demo_song())).generation_job().run()
        kernels.wait_until_loaded()
        print("the demo is ready")
        return
    out = Path(args.out)
    args.song, args.library, args.pin, args.beta, args.seed = demo_song(), None, [], None, None
    args.beats_per_bar, args.fps, args.plan_json, args.bpm = 4, None, str(out.with_suffix(".plan.json")), None
    args.method, args.param, args.tag = "authoring", [], []
    cmd_generate(args)


def ranged(kind: type, lo: float | None = None, hi: float | None = None):
    """An argparse type: ``kind`` (int or float), finite, within [lo, hi]."""
    def parse(text: str):
        try:
            value = checks.integer(float(text), "value") if kind is int else checks.number(float(text), "value")
        except (ValueError, checks.FieldError):
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a finite number'}")
        if lo is not None and value < lo or hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{text} is outside {lo}..{hi}")
        return value
    parse.__name__ = kind.__name__
    return parse


def tracker_arg(parser: argparse.ArgumentParser) -> None:
    from .music.beats import TRACKERS
    parser.add_argument("--tracker", choices=TRACKERS,
                        help="beat tracker (default: $CHOREO_BEAT_TRACKER, else auto: madmom when installed)")


def build_parser() -> argparse.ArgumentParser:
    from .methods import DEFAULT_METHOD, METHODS
    from .search import DEFAULT_COUNT, DEFAULT_RHO, MAX_COUNT, MIN_COUNT
    p = argparse.ArgumentParser(prog="choreo", description="Choreograph a dance to a song from a motion library.")
    sub = p.add_subparsers(dest="command", required=True)

    lib = sub.add_parser("library", help="build or inspect a motion library").add_subparsers(dest="action", required=True)
    b = lib.add_parser("build", help="import a folder of BVH dances")
    b.add_argument("dir")
    b.add_argument("--out", required=True)
    b.add_argument("--bpm", type=ranged(float, *checks.BPM), help="tempo for dances without music or JSON bpm")
    b.add_argument("--mirror", action="store_true", help="add a left-right mirrored copy of every dance")
    b.add_argument("--beats-per-bar", type=ranged(int, *checks.BEATS_PER_BAR),
                   help="meter of dances whose JSON gives none (default: detected from their music)")
    b.add_argument("--strict", action="store_true",
                   help="refuse the folder when any file cannot be imported (default: skip it with a warning)")
    tracker_arg(b)
    b.set_defaults(fn=cmd_library_build)
    i = lib.add_parser("info", help="dances, skeleton and segments of a library")
    i.add_argument("lib")
    i.add_argument("--json", action="store_true")
    i.add_argument("--features", action="store_true", help="each segment's music and motion features by name")
    i.add_argument("--correlations", action="store_true", help="music-motion feature pairs that move together")
    i.add_argument("--min-r", type=ranged(float, 0.0, 1.0), default=0.5, help="smallest |r| shown (default 0.5)")
    i.set_defaults(fn=cmd_library_info)

    def song_args(q):
        q.add_argument("song")
        q.add_argument("--beats-per-bar", type=ranged(int, *checks.BEATS_PER_BAR),
                       help="the meter (default: detected, 3 or 4)")
        q.add_argument("--bpm", type=ranged(float, *checks.BPM), help="tempo hint for the beat tracker")
        tracker_arg(q)

    a = sub.add_parser("analyze", help="tempo, beats, bars and per-bar climax of a song")
    song_args(a)
    a.add_argument("--json", action="store_true")
    a.add_argument("--novelty", action="store_true", help="also the audio novelty curve, boundaries and segments")
    a.set_defaults(fn=cmd_analyze)

    m = sub.add_parser("methods", help="the generation methods with their parameters and defaults")
    m.add_argument("--json", action="store_true")
    m.set_defaults(fn=cmd_methods)

    def method_args(q):
        q.add_argument("--method", default=DEFAULT_METHOD, choices=list(METHODS))
        q.add_argument("--param", nargs="*", default=[], metavar="KEY=VALUE", help="a parameter of the method")
        q.add_argument("--tag", nargs="*", default=[], metavar="KEY=VALUE", help="only dances with this tag")

    s = sub.add_parser("search", help="one relevance-feedback round for a bar")
    song_args(s)
    s.add_argument("--library")
    s.add_argument("--bar", type=ranged(int, 0), required=True)
    s.add_argument("--like", nargs="*", default=[])
    s.add_argument("--shown", nargs="*", default=[])
    s.add_argument("--round", type=ranged(int, 0), default=0)
    s.add_argument("--count", type=ranged(int, MIN_COUNT, MAX_COUNT), default=DEFAULT_COUNT)
    s.add_argument("--rho", type=ranged(float, 0.0, 1.0), default=DEFAULT_RHO)
    s.add_argument("--json", action="store_true")
    method_args(s)
    s.set_defaults(fn=cmd_search)

    g = sub.add_parser("generate", help="fill every bar and write the dance as BVH")
    song_args(g)
    g.add_argument("--library", help="a library file or folder (default: the built-in demo)")
    g.add_argument("--out", required=True)
    g.add_argument("--pin", nargs="*", default=[], metavar="BAR=ID")
    g.add_argument("--beta", type=ranged(float, 0.0, 1.0), help="the authoring method's beta (same as --param beta=B)")
    g.add_argument("--seed", type=ranged(int, 0), help="the method's seed (random walk; ties of the authoring fill)")
    g.add_argument("--fps", type=ranged(float, 1.0, 1000.0), help="frame rate of the BVH (default: the library's)")
    g.add_argument("--plan-json")
    method_args(g)
    g.set_defaults(fn=cmd_generate)

    e = sub.add_parser("evaluate", help="beat, seam and foot-skating metrics of a dance")
    e.add_argument("dance")
    e.add_argument("--audio", required=True)
    e.add_argument("--beats-per-bar", type=ranged(int, *checks.BEATS_PER_BAR),
                   help="the meter (default: detected, 3 or 4)")
    tracker_arg(e)
    e.add_argument("--plan", help="the plan JSON of the dance (choreo generate --plan-json), to measure its seams "
                                  "and compare it with the source frames it plays")
    e.add_argument("--library", help="the library the plan plays (default: the one the plan names)")
    e.add_argument("--json", action="store_true")
    e.set_defaults(fn=cmd_evaluate)

    r = sub.add_parser("render", help="render a dance to an MP4 video with its song")
    r.add_argument("dance")
    r.add_argument("--audio")
    r.add_argument("--out", required=True)
    r.add_argument("--size", default="1280x720")
    r.add_argument("--fps", type=ranged(float, 1.0, 240.0), default=30.0)
    r.add_argument("--camera", choices=["follow", "fixed"], default="follow")
    r.set_defaults(fn=cmd_render)

    t = sub.add_parser("train", help="train the two-level choreographer's models on a library (cached)")
    t.add_argument("lib", nargs="?", help="a library file or folder (default: the built-in demo)")
    t.add_argument("--epochs", type=ranged(int, 1, 10000), default=50, help="transformer epochs (default 50)")
    t.add_argument("--autoencoder-epochs", type=ranged(int, 1, 10000), default=200,
                   help="segment autoencoder epochs (default 200)")
    t.add_argument("--retrain", action="store_true", help="train again even when the cache holds models")
    t.add_argument("--out", help="also save the models to this file")
    t.set_defaults(fn=cmd_train)
    d = sub.add_parser("demo", help="make a dance from the built-in demo song and library")
    d.add_argument("--out", default="out/demo_dance.bvh")
    d.add_argument("--prepare", action="store_true",
                   help="only compute and cache what the studio's demo needs (set-up does this once)")
    d.set_defaults(fn=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(format="choreo: %(message)s", level=logging.INFO, stream=sys.stderr)
    # --tracker reaches every analysis of this run, the library import's included
    saved_tracker = os.environ.get("CHOREO_BEAT_TRACKER")
    if getattr(args, "tracker", None):
        os.environ["CHOREO_BEAT_TRACKER"] = args.tracker
    try:
        args.fn(args)
    except ChoreoError as exc:
        print(f"choreo: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"choreo: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    finally:
        if saved_tracker is None:
            os.environ.pop("CHOREO_BEAT_TRACKER", None)
        else:
            os.environ["CHOREO_BEAT_TRACKER"] = saved_tracker
    return 0


if __name__ == "__main__":
    sys.exit(main())
