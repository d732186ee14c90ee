"""A library prepared for the two-level choreographer: its dance words, their LMA features,
embeddings and synonym clusters, and the two trained models, cached by content.

**LMA features** of a word, 16 numbers: the maximum and the mean over its frames of
eight quantities, in skeleton scales: the distance between the hands, each hand's
distance to its hip, the distance between the feet, and the acceleration of each hand
and each foot (scales per second squared).

**Synonym clusters**: k-means (scikit-learn) of the embeddings, k = clip(sqrt(W / 2),
2, 64) for W words; the cluster means are kept.

Training mirrors every dance where the skeleton allows it (augmentation), unless the
library already holds mirrored copies. The models live in the content-keyed cache
(``two-level`` folder, MODEL_VERSION, keyed by the library's dances and join features and
the training settings): a changed library is trained again, and an unreadable or stale
model file is reported and replaced, never used.
"""
from __future__ import annotations

import io
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ... import cache
from ...errors import ChoreoError
from ...fileio import atomic_write_bytes
from ...library import Library, mirror_motion
from ...motion.kinematics import joint_positions
from .pose import pose_vectors, word_tensor
from .words import dance_words, emphases

MODEL_VERSION = b"two-level-2"  # 2: emphases at 0.75 of the nearby peak speed
AUTOENCODER_EPOCHS = 200
log = logging.getLogger("choreo")
Progress = Callable[[float, str], None]


@dataclass
class Vocabulary:
    """The library's dance words, row w for word w.

    dance, start, stop [W] int: frames [start, stop) of library dance ``dance``;
    emphasis [W] int (absolute frame, -1 for a connection); beats [W] float: the beats
    it spans in its source dance; lma [W, 16]; embedding [W, E]; cluster [W] int;
    means [C, E] the cluster means.
    """

    dance: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    emphasis: np.ndarray
    beats: np.ndarray
    lma: np.ndarray
    embedding: np.ndarray
    cluster: np.ndarray
    means: np.ndarray

    def __len__(self) -> int:
        return len(self.dance)


def lma_features(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float) -> np.ndarray:
    """[T, 8] per frame: hands distance, left and right hand to hip, feet distance, and the
    accelerations of the left hand, right hand, left foot, right foot."""
    p = lambda role: positions[:, roles[role]]
    dist = lambda a, b: np.linalg.norm(p(a) - p(b), axis=1)
    accel = lambda role: np.linalg.norm(np.gradient(np.gradient(p(role), axis=0), axis=0), axis=1) * fps ** 2
    columns = [dist("left_hand", "right_hand"), dist("left_hand", "left_hip"), dist("right_hand", "right_hip"),
               dist("left_foot", "right_foot")] + [accel(r) for r in ("left_hand", "right_hand", "left_foot",
                                                                       "right_foot")]
    return np.stack(columns, axis=1) / scale


def word_lma(per_frame: np.ndarray, start: int, stop: int) -> np.ndarray:
    """[16] the maximum and the mean of each per-frame LMA quantity [T, 8] over frames [start, stop)."""
    span = per_frame[start:stop]
    return np.concatenate([span.max(axis=0), span.mean(axis=0)])


@dataclass
class DanceWords:
    """One dance's words and the arrays the models read."""

    dance: int
    words: list
    tensors: np.ndarray  # [n, L, D]
    lma: np.ndarray  # [n, 16]
    beats: np.ndarray  # [n]


def dance_words_of(lib: Library, d: int, motion=None) -> DanceWords:
    """The words of library dance ``d`` (or of ``motion`` played in its place, e.g. its mirror)."""
    dance = lib.dances[d]
    motion = motion or dance.motion
    pos = joint_positions(motion)
    vectors = pose_vectors(motion, lib.roles)
    words = dance_words(motion.n_frames, emphases(pos, motion.fps))
    per_frame = lma_features(pos, lib.roles, motion.fps, lib.skeleton.scale())
    beat = 60.0 / dance.grid.tempo
    return DanceWords(d, words, np.stack([word_tensor(vectors, w) for w in words]),
                      np.stack([word_lma(per_frame, w.start, w.stop) for w in words]),
                      np.array([w.length / motion.fps / beat for w in words]))


def models_key(lib: Library, epochs: int, autoencoder_epochs: int) -> str:
    parts = [MODEL_VERSION, f"{epochs}/{autoencoder_epochs}".encode(), lib.features.shape.tobytes(), lib.features.exit_dir.tobytes()]
    parts += [f"{d.name}|{d.mirrored}|{d.motion.n_frames}|{d.grid.tempo:.6f}".encode() for d in lib.dances]
    return cache.content_key(*parts)


def model_path(lib: Library, epochs: int, autoencoder_epochs: int = AUTOENCODER_EPOCHS) -> Path:
    """Where the cache keeps the library's models trained with these settings."""
    return cache.cache_dir() / "two-level" / f"{models_key(lib, epochs, autoencoder_epochs)}.pt"


def train_models(lib: Library, epochs: int = 50, autoencoder_epochs: int = AUTOENCODER_EPOCHS, seed: int = 0,
                 progress: Progress | None = None) -> dict:
    """The autoencoder and the transformer trained on the library's words (see the module docstring)."""
    from .models import train_autoencoder, train_transformer
    report = progress or (lambda f, m: None)
    report(0.0, "cutting the dances into words")
    own = [dance_words_of(lib, d) for d in range(len(lib.dances))]
    mirrored = []
    if not any(d.mirrored for d in lib.dances):
        for d in range(len(lib.dances)):
            try:
                mirrored.append(dance_words_of(lib, d, mirror_motion(lib.dances[d].motion)))
            except ChoreoError:  # an asymmetric skeleton: no augmentation
                break
    material = own + mirrored
    ae, _ = train_autoencoder(np.concatenate([m.tensors for m in material]), autoencoder_epochs, seed,
                              lambda f, m: report(0.05 + 0.45 * f, m))
    import torch
    with torch.no_grad():
        sequences = [ae.embed(torch.as_tensor(m.tensors, dtype=torch.float32)).numpy() for m in material]
    transformer, history = train_transformer(sequences, epochs, seed, progress=lambda f, m: report(0.5 + 0.5 * f, m))
    return {"autoencoder": ae, "transformer": transformer, "loss": history.train}


def save_models(path: Path, models: dict) -> None:
    import torch
    buf = io.BytesIO()
    torch.save({"version": MODEL_VERSION.decode(), "features": int(models["autoencoder"].mean.numel()),
                "embedding": int(models["transformer"].project_in.in_features),
                "autoencoder": models["autoencoder"].state_dict(),
                "transformer": models["transformer"].state_dict(), "loss": list(models["loss"])}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_models(path: Path) -> dict:
    """Models saved by ``save_models``; ChoreoError naming the file when it is damaged or stale."""
    import torch
    from .models import NextWordTransformer, SegmentAutoencoder
    try:
        saved = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(saved, dict) or saved.get("version") != MODEL_VERSION.decode():
            raise ValueError(f"format {saved.get('version') if isinstance(saved, dict) else '?'}, "
                             f"not {MODEL_VERSION.decode()}")
        ae = SegmentAutoencoder(saved["features"])
        ae.load_state_dict(saved["autoencoder"])
        transformer = NextWordTransformer(saved["embedding"])
        transformer.load_state_dict(saved["transformer"])
    except Exception as exc:  # torch raises many kinds (pickle, zip, runtime) for a bad file
        raise ChoreoError(f"{path}: not a usable two-level model ({type(exc).__name__}: {exc})") from None
    ae.eval()
    transformer.eval()
    return {"autoencoder": ae, "transformer": transformer, "loss": saved.get("loss", [])}


def library_models(lib: Library, epochs: int = 50, progress: Progress | None = None, retrain: bool = False,
                   autoencoder_epochs: int = AUTOENCODER_EPOCHS) -> dict:
    """The library's trained models from the cache, trained (and cached) when there are none
    or the cached file cannot be used."""
    path = model_path(lib, epochs, autoencoder_epochs)
    if path.is_file() and not retrain:
        try:
            return load_models(path)
        except ChoreoError as exc:
            log.warning("%s; training the models again", exc)
    models = train_models(lib, epochs, autoencoder_epochs, progress=progress)
    try:
        save_models(path, models)
    except OSError:
        pass  # a read-only cache only costs the training next time
    return models


def build_vocabulary(lib: Library, models: dict, seed: int = 0) -> Vocabulary:
    """Every library dance's words with their features, embeddings and clusters."""
    import torch
    from sklearn.cluster import KMeans
    parts = [dance_words_of(lib, d) for d in range(len(lib.dances))]
    with torch.no_grad():
        embedding = np.concatenate([models["autoencoder"].embed(torch.as_tensor(p.tensors, dtype=torch.float32))
                                    .numpy() for p in parts])
    k = int(np.clip(round(np.sqrt(len(embedding) / 2)), 2, 64))
    kmeans = KMeans(n_clusters=min(k, len(embedding)), n_init=4, random_state=seed).fit(embedding)
    cat = lambda f: np.concatenate([f(p) for p in parts])
    return Vocabulary(dance=cat(lambda p: np.full(len(p.words), p.dance)),
                      start=cat(lambda p: np.array([w.start for w in p.words])),
                      stop=cat(lambda p: np.array([w.stop for w in p.words])),
                      emphasis=cat(lambda p: np.array([-1 if w.emphasis is None else w.emphasis for w in p.words])),
                      beats=cat(lambda p: p.beats), lma=cat(lambda p: p.lma), embedding=embedding,
                      cluster=kmeans.labels_.astype(int), means=kmeans.cluster_centers_)
