"""The two learned parts of the two-level choreographer (PyTorch, CPU).

**Segment autoencoder** in the style of Holden et al. (2016): words of WORD_FRAMES
pose vectors [L, D], normalised per feature, go through 1-D convolutions over time
(kernel 5), ReLU and temporal max-pooling by 2, twice (D -> 64 -> 16 channels, L ->
L / 4 frames); the decoder mirrors it (upsampling by 2, convolution, ReLU). A word's
embedding is the code, flattened: 16 x 8 = 128 numbers; about 28 k weights for the
demo's 68-number pose vector.

**Next-word transformer**: the embeddings of the CONTEXT previous words (the first
repeated where a dance has fewer), each projected to 64 numbers plus a learned position,
through two encoder layers (4 heads, feed-forward 128), the last position's output
projected back to an embedding: the prediction of the next word's embedding. Loss:
mean squared error to the true next embedding. Trained as in the paper: Adam (beta1
0.9, beta2 0.999, eps 1e-8), batch 32, learning rate 0.003 decayed by e^-0.05 per
epoch, 50 epochs.
"""
from __future__ import annotations

from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np
import torch
from torch import nn

CONTEXT = 8
CODE_CHANNELS = 16
LEARNING_RATE = 0.003
DECAY = float(np.exp(-0.05))
BATCH = 32
EPOCHS = 50
# 1: PyTorch's intra-op threads off while training; 0: its default (every core)
TRAINING_THREADS = 1

Progress = Callable[[float, str], None]


class SegmentAutoencoder(nn.Module):
    def __init__(self, features: int, hidden: int = 64, code: int = CODE_CHANNELS, kernel: int = 5) -> None:
        super().__init__()
        pad = kernel // 2
        self.encoder = nn.Sequential(nn.Conv1d(features, hidden, kernel, padding=pad), nn.ReLU(), nn.MaxPool1d(2),
                                     nn.Conv1d(hidden, code, kernel, padding=pad), nn.ReLU(), nn.MaxPool1d(2))
        self.decoder = nn.Sequential(nn.Upsample(scale_factor=2), nn.Conv1d(code, hidden, kernel, padding=pad),
                                     nn.ReLU(), nn.Upsample(scale_factor=2), nn.Conv1d(hidden, features, kernel,
                                                                                        padding=pad))
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("std", torch.ones(features))

    def forward(self, words: torch.Tensor) -> torch.Tensor:
        """Reconstructed words [N, L, D] of words [N, L, D] (L a multiple of 4)."""
        z = self.encoder(((words - self.mean) / self.std).transpose(1, 2))
        return self.decoder(z).transpose(1, 2) * self.std + self.mean

    def embed(self, words: torch.Tensor) -> torch.Tensor:
        """Embeddings [N, 16 L / 4] of words [N, L, D]."""
        return self.encoder(((words - self.mean) / self.std).transpose(1, 2)).flatten(1)


class NextWordTransformer(nn.Module):
    def __init__(self, embedding: int, context: int = CONTEXT, width: int = 64, heads: int = 4,
                 layers: int = 2) -> None:
        super().__init__()
        self.context = context
        self.project_in = nn.Linear(embedding, width)
        self.position = nn.Parameter(torch.zeros(context, width))
        layer = nn.TransformerEncoderLayer(width, heads, dim_feedforward=2 * width, dropout=0.0, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.project_out = nn.Linear(width, embedding)

    def forward(self, context: torch.Tensor) -> torch.Tensor:
        """The next embedding [B, E] after contexts [B, CONTEXT, E]."""
        h = self.encoder(self.project_in(context) + self.position)
        return self.project_out(h[:, -1])


def contexts(sequence: np.ndarray, context: int = CONTEXT) -> tuple[np.ndarray, np.ndarray]:
    """Every (previous ``context`` embeddings, next embedding) pair of one dance's word
    embeddings [n, E]: [n - 1, context, E] and [n - 1, E]; the first word is repeated
    where fewer came before."""
    n = len(sequence)
    index = np.arange(1, n)[:, None] - context + np.arange(context)[None]
    return sequence[np.maximum(index, 0)], sequence[1:]


@dataclass
class TrainingLog:
    """Loss per epoch (training, and validation when some was held out)."""

    train: list[float] = field(default_factory=list)
    validation: list[float] = field(default_factory=list)


@contextmanager
def one_thread() -> Iterator[None]:
    """PyTorch on one intra-op thread while the block runs. These models are small: two threads
    gain a third on an idle machine, but with the other core busy they wait on each other and
    take twice as long (benchmarks/bench_two_level.py --threads times both)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _fit(model: nn.Module, inputs: torch.Tensor, targets: torch.Tensor, loss_of: Callable, epochs: int,
         lr: float, seed: int, progress: Progress | None, what: str,
         validation: tuple[torch.Tensor, torch.Tensor] | None = None) -> TrainingLog:
    """Adam (0.9, 0.999, 1e-8), batches of BATCH, the learning rate decayed by DECAY per epoch,
    on ``TRAINING_THREADS`` intra-op threads."""
    with one_thread() if TRAINING_THREADS == 1 else nullcontext():
        return _epochs(model, inputs, targets, loss_of, epochs, lr, seed, progress, what, validation)


def _epochs(model: nn.Module, inputs: torch.Tensor, targets: torch.Tensor, loss_of: Callable, epochs: int,
            lr: float, seed: int, progress: Progress | None, what: str,
            validation: tuple[torch.Tensor, torch.Tensor] | None) -> TrainingLog:
    generator = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.Adam(model.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimiser, DECAY)
    log = TrainingLog()
    for epoch in range(epochs):
        model.train()
        order = torch.randperm(len(inputs), generator=generator)
        total = 0.0
        for start in range(0, len(inputs), BATCH):
            batch = order[start:start + BATCH]
            optimiser.zero_grad()
            loss = loss_of(model(inputs[batch]), targets[batch])
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
            if progress is not None and start + BATCH < len(inputs):
                # within an epoch too: a cancel (the user quits) is heard after one batch
                progress((epoch + (start + BATCH) / len(inputs)) / epochs, f"{what}: epoch {epoch + 1} of {epochs}")
        schedule.step()
        log.train.append(total / len(inputs))
        if validation is not None:
            model.eval()
            with torch.no_grad():
                log.validation.append(float(loss_of(model(validation[0]), validation[1])))
        if progress is not None:
            progress((epoch + 1) / epochs, f"{what}: epoch {epoch + 1} of {epochs}, loss {log.train[-1]:.4g}")
    model.eval()
    return log


def train_autoencoder(words: np.ndarray, epochs: int = 200, seed: int = 0,
                      progress: Progress | None = None) -> tuple[SegmentAutoencoder, TrainingLog]:
    """An autoencoder fitted to words [N, L, D] (Adam at 0.001: the paper gives no schedule for it)."""
    torch.manual_seed(seed)
    x = torch.as_tensor(words, dtype=torch.float32)
    model = SegmentAutoencoder(x.shape[2])
    model.mean.copy_(x.mean(dim=(0, 1)))
    model.std.copy_(x.std(dim=(0, 1)).clamp_min(1e-3))
    mse = lambda out, target: (((out - target) / model.std) ** 2).mean()  # every feature counts alike
    log = _fit(model, x, x, mse, epochs, 1e-3, seed, progress, "autoencoder")
    return model, log


def train_transformer(sequences: list[np.ndarray], epochs: int = EPOCHS, seed: int = 0, holdout: float = 0.0,
                      progress: Progress | None = None) -> tuple[NextWordTransformer, TrainingLog]:
    """A next-word transformer fitted to dances' word embeddings (a list of [n_i, E]); the last
    ``holdout`` fraction of the pairs (in dance order) is kept out for validation."""
    torch.manual_seed(seed)
    pairs = [contexts(s) for s in sequences if len(s) > 1]
    inputs = torch.as_tensor(np.concatenate([c for c, _ in pairs]), dtype=torch.float32)
    targets = torch.as_tensor(np.concatenate([t for _, t in pairs]), dtype=torch.float32)
    cut = len(inputs) - int(round(holdout * len(inputs)))
    validation = (inputs[cut:], targets[cut:]) if cut < len(inputs) else None
    model = NextWordTransformer(inputs.shape[2])
    mse = lambda out, target: ((out - target) ** 2).mean()
    log = _fit(model, inputs[:cut], targets[:cut], mse, epochs, LEARNING_RATE, seed, progress, "choreographer",
               validation)
    return model, log
