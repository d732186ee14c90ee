"""``two-level``: the two-level choreographer of Cheng & Wang (2024) as a generation method.

The high level (a transformer over dance-word embeddings) predicts the next word's
embedding; the low level matches a library word to it (``matcher``) and puts its
emphasis on the next beat (``synchroniser``). Pins hold: a pinned span is danced as is,
its embedding conditions the prediction after it, and the words before it are cut or
slowed so that the dance meets it on time. The models are trained on the library's
motion alone, on first use, and cached (``vocabulary``).
"""
from __future__ import annotations

import numpy as np

from ...plan import Placement, Plan
from ..base import Method, MethodError, Parameter, Request, pin_placement
from .matcher import expected_lma, length_ratios, match
from .pose import pose_vectors, word_tensor
from .synchroniser import TimedWord, join, timed_word
from .words import Word, dance_words, emphases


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
        import torch
        lib, song = request.library, request.song
        models, vocab = self.prepared(lib)
        fps = lib.fps
        beats = song.grid.beats
        song_beat = 60.0 / song.grid.tempo
        seconds = (vocab.stop - vocab.start) / fps
        ratios, _ = length_ratios(vocab, seconds, song_beat)
        allowed = np.ones(len(vocab), bool)
        if request.allowed is not None:
            dance_ok = np.zeros(len(lib.dances), bool)
            dance_ok[[s.dance for s, ok in zip(lib.segments, request.allowed) if ok]] = True
            allowed = dance_ok[vocab.dance]
        features = song.features
        energy = lambda a, b: float(features.rms[(features.frame_times >= a) & (features.frame_times < b)].mean()) \
            if np.any((features.frame_times >= a) & (features.frame_times < b)) else 0.0
        typical = float(np.median(seconds))
        rng = np.random.default_rng(self.params["seed"])
        history = [vocab.embedding[int(np.argmin(((vocab.embedding - vocab.means[rng.integers(len(vocab.means))])
                                                  ** 2).sum(axis=1)))]]
        lma_history, energy_history = [], []

        def predict() -> np.ndarray:
            context = np.stack(history[-models["transformer"].context:])
            context = np.concatenate([np.repeat(context[:1], models["transformer"].context - len(context), 0), context])
            with torch.no_grad():
                return models["transformer"](torch.as_tensor(context[None], dtype=torch.float32))[0].numpy()

        placements: list[Placement] = []
        start = float(request.bars[0, 0])
        pins = sorted(request.pins, key=lambda p: p.start)
        for g0, g1, before, after in request.gaps():
            while pins and pins[0].end <= g0 + 1e-6:
                pin = pins.pop(0)
                placements.append(pin_placement(request, pin))
                history.append(self._embed_segment(lib, models, lib.index(pin.segment)))
            placements += self._fill(vocab, lib, g0, g1, beats, song_beat, seconds, ratios, allowed, predict,
                                     history, lma_history, energy_history, energy, typical)
        placements += [pin_placement(request, p) for p in pins]
        placements.sort(key=lambda p: p.start)
        if not placements or placements[0].start > start + 1e-6:
            raise MethodError("two-level: the song's first bar was not danced")
        return Plan(self.name, dict(self.params), placements, 0.0, bar_based=False)

    def _embed_segment(self, lib, models, m: int) -> np.ndarray:
        """The embedding of a library segment danced as one word (a pin, as context)."""
        import torch
        from ...motion.kinematics import joint_positions
        clip = lib.clip(m)
        found = emphases(joint_positions(clip), clip.fps)
        word = dance_words(clip.n_frames, found[:1])[0] if len(found) else Word(0, clip.n_frames, None)
        word = Word(0, clip.n_frames, word.emphasis)
        tensor = word_tensor(pose_vectors(clip, lib.roles), word)
        with torch.no_grad():
            return models["autoencoder"].embed(torch.as_tensor(tensor[None], dtype=torch.float32))[0].numpy()

    def _fill(self, vocab, lib, g0, g1, beats, song_beat, seconds, ratios, allowed, predict, history,
              lma_history, energy_history, energy, typical) -> list[Placement]:
        """Words from song time g0 to g1, emphases on beats, meeting g1 on time."""
        fps = lib.fps
        placed: list[TimedWord] = []
        floor = g0 - 1e-9  # the next emphasis goes on a beat after this time
        drops = 0
        while True:
            t = placed[-1].end if placed else g0
            expected = expected_lma(np.array(lma_history), np.array(energy_history), energy(t, t + typical))
            w = match(vocab, predict(), ratios, expected, allowed)
            if w < 0:
                raise MethodError(f"two-level: no library word within 70-125 % of the length the song's tempo "
                                  f"({60 / song_beat:.1f} bpm) prefers")
            stretch = 1.0 / ratios[w]
            a, b = vocab.start[w] / fps, vocab.stop[w] / fps
            e = vocab.emphasis[w] / fps if vocab.emphasis[w] >= 0 else None
            if e is None:
                word = timed_word(w, a, b, None, stretch, None, start=t)
            else:
                later = beats[beats > floor + 1e-6]
                if not len(later) or later[0] >= g1:
                    break
                word = timed_word(w, a, b, e, stretch, float(later[0]))
            if word.end > g1 + 1e-6 and word.emphasis is not None and word.emphasis >= g1:
                break
            if placed and not join(placed[-1], word):
                floor = word.emphasis  # this beat is lost; the next word aims at the one after
                drops += 1
                if drops > 8:
                    break
                continue
            drops = 0
            if not placed:
                (word.trim_start if word.start < g0 else word.move_start)(g0)
            placed.append(word)
            floor = word.emphasis if word.emphasis is not None else floor
            history.append(vocab.embedding[w])
            lma_history.append(vocab.lma[w])
            energy_history.append(energy(word.start, word.end))
            if word.end >= g1 - 1e-6:
                break
        if not placed:  # a gap shorter than any word: the nearest word, played to fit it
            w = match(vocab, predict(), ratios, None, allowed)
            a, b = vocab.start[w] / fps, vocab.stop[w] / fps
            placed.append(TimedWord(int(w), [g0, g1], [a, b], None))
        last = placed[-1]
        (last.trim_end if last.end > g1 else last.move_end)(g1)
        return [self._placement(lib, vocab, word) for word in placed]

    def _placement(self, lib, vocab, word: TimedWord) -> Placement:
        dance = lib.dances[vocab.dance[word.word]]
        duration = word.end - word.start
        blend_in, blend_out = word.blend_in, word.blend_out
        if blend_in + blend_out > 0.9 * duration:  # the two windows must fit the word
            k = 0.9 * duration / (blend_in + blend_out)
            blend_in, blend_out = blend_in * k, blend_out * k
        return Placement(word.start, word.end, dance.name, dance.mirrored, word.source[0], word.source[-1],
                         {"kind": "beats", "target": [float(x) for x in word.target],
                          "source": [float(x) for x in word.source]}, blend_in, blend_out)
