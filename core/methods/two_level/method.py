"""``two-level``: the two-level choreographer of Cheng & Wang (2024) as a generation method.

The high level (a transformer over dance-word embeddings) predicts the next word's
embedding; the low level matches a library word to it (``matcher``) and puts its
emphasis on the next beat (``synchroniser``). Pins hold: a pinned span is danced as is,
its embedding conditions the prediction after it, and the words before it are cut or
slowed so that the dance meets it on time. The models are trained on the library's
motion alone, on first use, and cached (``vocabulary``).
"""
from __future__ import annotations

import time

import numpy as np

from ...plan import Placement, Plan
from ...stitch import TRANSITION
from ..base import Method, MethodError, Parameter, Request, pin_placement
from .matcher import expected_lma, length_ratios, match
from .pose import pose_vectors, word_tensor
from .synchroniser import TimedWord, join, timed_word
from .words import Word, emphases


def torch_missing() -> str | None:
    try:
        import torch  # noqa: F401
    except ImportError:
        return "needs PyTorch: pip install 'choreo-studio[transformer]'"
    return None


class TwoLevel(Method):
    name = "two-level"
    title = "Two-level transformer choreographer"
    summary = ("A transformer predicts the next dance word from the ones before; a matcher picks the library word "
               "of the nearest synonym cluster, tempo and LMA features; its emphasis lands on a beat.")
    PARAMETERS = (
        Parameter("epochs", 50, "training epochs of the transformer (the paper: 50)", low=1),
        Parameter("autoencoder_epochs", 200, "training epochs of the segment autoencoder", low=1),
        Parameter("seed", 0, "first word and clustering: the same seed gives the same dance", low=0),
        Parameter("join", "slerp", "how words join: 'slerp' cross-fades overlaps as the paper does, 'inertialise' "
                  "uses the engine's cubic seam correction (smoother seams)", choices=("slerp", "inertialise")),
        Parameter("ablate", "none", "leave one component out, for the ablation study: the transformer (a random "
                  "next word), the LMA matching (nearest embedding), or the synchroniser (no beats)",
                  choices=("none", "transformer", "lma", "synchroniser")),
    )

    @classmethod
    def unavailable(cls) -> str | None:
        return torch_missing()

    def needs_preparation(self, library) -> bool:
        from .vocabulary import model_path
        return getattr(self, "_prepared_for", None) is not library and \
            not model_path(library, self.params["epochs"], self.params["autoencoder_epochs"]).is_file()

    def prepare(self, library, progress=None) -> None:
        self.prepared(library, progress)

    def prepared(self, lib, progress=None):
        """(models, vocabulary) of the library, trained or read from the cache once per library."""
        from .vocabulary import build_vocabulary, library_models
        if getattr(self, "_prepared_for", None) is not lib:
            models = library_models(lib, self.params["epochs"], progress,
                                    autoencoder_epochs=self.params["autoencoder_epochs"])
            self._prepared = models, build_vocabulary(lib, models, self.params["seed"])
            self._prepared_for = lib
        return self._prepared

    def generate(self, request: Request) -> Plan:
        session = Session(self, request)
        placements: list[Placement] = []
        pins = sorted(request.pins, key=lambda p: p.start)
        for g0, g1, _, _ in request.gaps():
            while pins and pins[0].end <= g0 + 1e-6:
                pin = pins.pop(0)
                placements.append(pin_placement(request, pin))
                session.history.append(session.embed_segment(request.library.index(pin.segment)))
            placements += session.fill(g0, g1)
        placements += [pin_placement(request, p) for p in pins]
        placements.sort(key=lambda p: p.start)
        self.timings, self.chosen = session.timings, session.chosen
        # the synchroniser joins the words it overlaps; a pin's edges and a gap's first word
        # get the engine's correction window
        # a choreographer's sequence minimises no cost: the plan says none
        return Plan(self.name, dict(self.params), placements, None, bar_based=False).with_every_seam_joined(TRANSITION)

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        """One word danced over [start, end), predicted from the previous placement, its
        emphasis on the beat of the span nearest to where its own tempo puts it."""
        session = Session(self, request)
        if previous is not None:
            lib = request.library
            dance = lib.dances[lib.dance_index(previous.dance, previous.mirrored)]
            first, last = (int(round(t * lib.fps)) for t in (previous.source_start, previous.source_end))
            session.history.append(session.embed_clip(dance.motion.frames(first, max(last, first + 2))))
        return session.one_word(start, end)


class Session:
    """One generation's state: the library's words and models, the song's tempo and energy, and
    the words danced so far (the transformer's context and the LMA history)."""

    def __init__(self, method: TwoLevel, request: Request) -> None:
        lib, song = request.library, request.song
        self.lib, self.params = lib, method.params
        self.models, self.vocab = method.prepared(lib)
        vocab = self.vocab
        self.beats = song.grid.beats
        self.song_beat = 60.0 / song.grid.tempo
        seconds = (vocab.stop - vocab.start) / lib.fps
        self.ratios, _ = length_ratios(vocab, seconds, self.song_beat)
        self.allowed = np.ones(len(vocab), bool)
        if request.allowed is not None:
            dance_ok = np.zeros(len(lib.dances), bool)
            dance_ok[[s.dance for s, ok in zip(lib.segments, request.allowed) if ok]] = True
            self.allowed = dance_ok[vocab.dance]
        self.features = song.features
        self.typical = float(np.median(seconds))
        self.rng = np.random.default_rng(self.params["seed"])
        start = vocab.means[self.rng.integers(len(vocab.means))]
        self.history = [vocab.embedding[int(np.argmin(((vocab.embedding - start) ** 2).sum(axis=1)))]]
        self.lma_history: list[np.ndarray] = []
        self.energy_history: list[float] = []
        # what this generation did, for the benchmark: seconds per component, the words placed
        self.timings = {"choreographer": 0.0, "matcher": 0.0, "synchroniser": 0.0, "words": 0}
        self.chosen: list[int] = []

    def energy(self, a: float, b: float) -> float:
        """The song's mean RMS (2048-sample windows) over [a, b)."""
        inside = (self.features.frame_times >= a) & (self.features.frame_times < b)
        return float(self.features.rms[inside].mean()) if inside.any() else 0.0

    def predict(self) -> np.ndarray:
        import torch
        if self.params["ablate"] == "transformer":
            return self.vocab.embedding[self.rng.integers(len(self.vocab))]
        n = self.models["transformer"].context
        context = np.stack(self.history[-n:])
        context = np.concatenate([np.repeat(context[:1], n - len(context), 0), context])
        with torch.no_grad():
            return self.models["transformer"](torch.as_tensor(context[None], dtype=torch.float32))[0].numpy()

    def choose(self, t: float) -> int:
        """The next word for the dance at song time ``t`` (choreographer, then matcher)."""
        t0 = time.perf_counter()
        predicted = self.predict()
        t1 = time.perf_counter()
        expected = None if self.params["ablate"] == "lma" else expected_lma(
            np.array(self.lma_history), np.array(self.energy_history), self.energy(t, t + self.typical))
        w = match(self.vocab, predicted, self.ratios, expected, self.allowed)
        self.timings["choreographer"] += t1 - t0
        self.timings["matcher"] += time.perf_counter() - t1
        if w < 0:
            raise MethodError(f"two-level: no library word within 70-125 % of the length the song's tempo "
                              f"({60 / self.song_beat:.1f} bpm) prefers")
        return w

    def source_span(self, w: int) -> tuple[float, float, float | None]:
        """Source seconds of word w: start, end and emphasis (None for a connection, or when the
        synchroniser is left out)."""
        v, fps = self.vocab, self.lib.fps
        e = v.emphasis[w] / fps if v.emphasis[w] >= 0 and self.params["ablate"] != "synchroniser" else None
        return v.start[w] / fps, v.stop[w] / fps, e

    def danced(self, w: int, word: TimedWord) -> None:
        self.timings["words"] += 1
        self.chosen.append(int(w))
        self.history.append(self.vocab.embedding[w])
        self.lma_history.append(self.vocab.lma[w])
        self.energy_history.append(self.energy(word.start, word.end))

    def fill(self, g0: float, g1: float) -> list[Placement]:
        """Words from song time g0 to g1, emphases on beats, meeting g1 on time."""
        placed: list[TimedWord] = []
        floor = g0 - 1e-9  # the next emphasis goes on a beat after this time
        drops = 0
        while True:
            t = placed[-1].end if placed else g0
            w = self.choose(t)
            a, b, e = self.source_span(w)
            if e is None:
                word = timed_word(w, a, b, None, 1.0 / self.ratios[w], None, start=t)
            else:
                later = self.beats[self.beats > floor + 1e-6]
                if not len(later) or later[0] >= g1:
                    break
                word = timed_word(w, a, b, e, 1.0 / self.ratios[w], float(later[0]))
            t0 = time.perf_counter()
            kept = not placed or join(placed[-1], word)
            self.timings["synchroniser"] += time.perf_counter() - t0
            if not kept:
                floor = word.emphasis  # this beat is lost; the next word aims at the one after
                drops += 1
                if drops > 8:
                    break
                continue
            drops = 0
            if not placed:
                (word.trim_start if word.start < g0 else word.move_start)(g0)
            placed.append(word)
            self.danced(w, word)
            floor = word.emphasis if word.emphasis is not None else floor
            if word.end >= g1 - 1e-6:
                break
        if not placed:  # a gap shorter than any word: one word, played to fit it
            placed.append(self.fitted(self.choose(g0), g0, g1))
        last = placed[-1]
        (last.trim_end if last.end > g1 else last.move_end)(g1)
        return [self.placement(word) for word in placed]

    def fitted(self, w: int, start: float, end: float) -> TimedWord:
        """Word w played over exactly [start, end), its emphasis (if any) on the beat inside the
        span nearest to where the word's own timing puts it."""
        a, b, e = self.source_span(w)
        inside = self.beats[(self.beats > start + 1e-3) & (self.beats < end - 1e-3)]
        if e is None or not len(inside):
            return TimedWord(int(w), [start, end], [a, b], None)
        natural = start + (e - a) / (b - a) * (end - start)
        beat = float(inside[np.argmin(np.abs(inside - natural))])
        return TimedWord(int(w), [start, beat, end], [a, e, b], beat)

    def one_word(self, start: float, end: float) -> Placement:
        w = self.choose(start)
        word = self.fitted(w, start, end)
        self.danced(w, word)
        return self.placement(word)

    def placement(self, word: TimedWord) -> Placement:
        dance = self.lib.dances[self.vocab.dance[word.word]]
        duration = word.end - word.start
        blend_in, blend_out = word.blend_in, word.blend_out
        if blend_in + blend_out > 0.9 * duration:  # the two windows must fit the word
            k = 0.9 * duration / (blend_in + blend_out)
            blend_in, blend_out = blend_in * k, blend_out * k
        warp = {"kind": "beats", "target": [float(x) for x in word.target], "source": [float(x) for x in word.source]}
        if word.emphasis is not None:
            warp["emphasis"] = float(word.emphasis)  # the song time its emphasis falls on (a beat)
        return Placement(word.start, word.end, dance.name, dance.mirrored, word.source[0], word.source[-1],
                         warp, blend_in, blend_out,
                         join=word.join if self.params["join"] == "slerp" else "inertialise")

    def embed_clip(self, clip) -> np.ndarray:
        """The embedding of a motion danced as one word (a pin or the previous placement, as context)."""
        import torch
        from ...motion.kinematics import joint_positions
        found = emphases(joint_positions(clip), clip.fps)
        word = Word(0, clip.n_frames, int(found[0]) if len(found) else None)
        tensor = word_tensor(pose_vectors(clip, self.lib.roles), word)
        with torch.no_grad():
            return self.models["autoencoder"].embed(torch.as_tensor(tensor[None], dtype=torch.float32))[0].numpy()

    def embed_segment(self, m: int) -> np.ndarray:
        return self.embed_clip(self.lib.clip(m))
