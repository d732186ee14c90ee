"""The two-level choreographer as the paper evaluates it, printed as JSON.

    python benchmarks/bench_two_level.py [LIBRARY_FOLDER ...] [--song SONG] [--dances N] [--threads]

For the built-in demo library and for each library folder given: the training time
(cold cache, the default 50 transformer and 200 autoencoder epochs, 2 CPU threads),
and on the song (default: the demo song) the Beat Coverage and Beat Hit Rate of the
quality report, the motion diversity (mean pairwise distance between the mean word
embeddings of dances made with five seeds), the run time per word of the
choreographer, the matcher and the synchroniser, and the ablation that leaves each
component out in turn. First, and alone with ``--threads``: a short training of the demo's
models with one PyTorch thread and with its default threads, idle and with the other core
busy (``training_threads``). ``--dances N`` adds a library of N demo-style dances (22 bars each,
without music) made for the purpose: the issue's 30-dance training target.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SEEDS = range(5)
ABLATIONS = ("none", "transformer", "lma", "synchroniser")


def evaluate(song: str, library: str | None) -> dict:
    from core.project import Project
    from core.methods.two_level.vocabulary import library_models
    project = Project(song_path=song, library_path=library, method="two-level")
    lib = project.library
    start = time.perf_counter()
    library_models(lib)
    out = {"library": library or "demo", "dances": len(lib.dances), "train_s": round(time.perf_counter() - start, 1)}
    for ablate in ABLATIONS:
        reports, dance_means, timing = [], [], {"choreographer": 0.0, "matcher": 0.0, "synchroniser": 0.0, "words": 0}
        for seed in SEEDS:
            project.method_parameters = {"two-level": {"seed": seed, "ablate": ablate}}
            project.changed("parameters")
            method = project.method_object()
            project.generate()
            for k, v in method.timings.items():
                timing[k] += v
            reports.append(project.quality_report())
            vocab = method.prepared(lib)[1]
            dance_means.append(vocab.embedding[method.chosen].mean(axis=0))
        means = np.array(dance_means)
        pairs = [np.linalg.norm(a - b) for i, a in enumerate(means) for b in means[i + 1:]]
        words = max(timing["words"], 1)
        out[ablate if ablate != "none" else "full"] = {
            "beat_coverage": round(float(np.mean([r["beat_coverage"] for r in reports])), 3),
            "beat_hit_rate": round(float(np.mean([r["beat_hit_rate"] for r in reports])), 3),
            "diversity": round(float(np.mean(pairs)), 3),
            "ms_per_word": {k: round(1000 * timing[k] / words, 2) for k in ("choreographer", "matcher", "synchroniser")},
        }
    return out


def training_threads(epochs: int = 4, autoencoder_epochs: int = 20) -> dict:
    """Seconds to train the demo library's models (a short training), with one intra-op thread
    (``models.TRAINING_THREADS = 1``, the default) and with PyTorch's default threads, each with
    the machine idle and with the other core kept busy by another process."""
    import subprocess
    from core.library import load_library
    from core.methods.two_level import models
    from core.methods.two_level.vocabulary import train_models
    from resources.demo import demo_library_path
    lib = load_library(demo_library_path())
    out = {"epochs": epochs, "autoencoder_epochs": autoencoder_epochs}
    for load in ("idle", "other core busy"):
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if load != "idle" else None
        try:
            for threads in (1, 0):
                models.TRAINING_THREADS = threads
                start = time.perf_counter()
                train_models(lib, epochs, autoencoder_epochs)
                out[f"{load}, {'one thread' if threads == 1 else 'default threads'}_s"] = \
                    round(time.perf_counter() - start, 1)
        finally:
            models.TRAINING_THREADS = 1
            if busy is not None:
                busy.kill()
    return out


def main(argv: list[str]) -> list[dict]:
    from resources.demo import demo_song
    song = str(demo_song())
    if "--song" in argv:
        song = argv[argv.index("--song") + 1]
        argv = [a for a in argv if a not in ("--song", song)]
    os.environ.setdefault("CHOREO_CACHE", tempfile.mkdtemp(prefix="bench-two-level-"))  # a cold cache
    if "--dances" in argv:
        n = argv[argv.index("--dances") + 1]
        argv = [a for a in argv if a not in ("--dances", n)]
        from resources.demo import DANCE_TEMPI, write_dances
        folder = Path(tempfile.mkdtemp(prefix=f"bench-{n}-dances-"))
        write_dances(folder, [DANCE_TEMPI[i % len(DANCE_TEMPI)] + 2 * (i // len(DANCE_TEMPI)) for i in range(int(n))],
                     music=False)
        argv.append(str(folder))
    if "--threads" in argv:
        return [training_threads()]
    return [training_threads(), evaluate(song, None)] + [evaluate(song, folder) for folder in argv]


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:]), indent=2))
