"""The two-level choreographer's learned parts: the autoencoder reconstructs words it never saw
better than their mean pose; the transformer learns an order a copy of the last word cannot."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from core.methods.two_level.models import contexts, train_autoencoder, train_transformer  # noqa: E402
from core.methods.two_level.pose import pose_vectors, word_tensor  # noqa: E402
from core.methods.two_level.words import dance_words, emphases  # noqa: E402
from core.motion.kinematics import joint_positions  # noqa: E402


def words_of(dance, roles):
    vectors = pose_vectors(dance.motion, roles)
    words = dance_words(len(vectors), emphases(joint_positions(dance.motion), dance.motion.fps))
    return np.stack([word_tensor(vectors, w) for w in words])


def test_the_autoencoder_reconstructs_held_out_words_better_than_their_mean_pose(demo_library):
    lib = demo_library
    train = np.concatenate([words_of(d, lib.roles) for d in lib.dances[:-2]])
    held_out = np.concatenate([words_of(d, lib.roles) for d in lib.dances[-2:]])
    model, log = train_autoencoder(train, epochs=120)
    assert log.train[-1] < 0.2 * log.train[0]
    with torch.no_grad():
        recon = model(torch.as_tensor(held_out, dtype=torch.float32)).numpy()
    std = model.std.numpy()
    error = (((recon - held_out) / std) ** 2).mean()
    mean_pose = (((held_out - held_out.mean(axis=1, keepdims=True)) / std) ** 2).mean()
    assert error < 0.5 * mean_pose


def test_contexts_pair_each_word_with_the_ones_before_it():
    seq = np.arange(5.0)[:, None]
    inputs, targets = contexts(seq, context=3)
    assert inputs[:, :, 0].tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3]]
    assert targets[:, 0].tolist() == [1, 2, 3, 4]


def test_the_transformer_beats_copying_the_last_word_on_a_learnable_order():
    rng = np.random.default_rng(0)
    moves = rng.normal(size=(5, 24))  # five distinct moves, danced in a cycle
    sequences = []
    for _ in range(12):
        order = np.arange(rng.integers(0, 5), rng.integers(0, 5) + 30) % 5
        sequences.append(moves[order] + 0.05 * rng.normal(size=(len(order), 24)))
    model, log = train_transformer(sequences, epochs=50, holdout=0.25)
    pairs = [contexts(s) for s in sequences]
    inputs = np.concatenate([c for c, _ in pairs])
    targets = np.concatenate([t for _, t in pairs])
    cut = len(inputs) - int(round(0.25 * len(inputs)))
    copy_last = ((inputs[cut:, -1] - targets[cut:]) ** 2).mean()
    assert log.validation[-1] < 0.2 * copy_last
