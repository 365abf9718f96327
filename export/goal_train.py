"""Training the goal profile's network (export/goal_models.py) on labelled view pairs.

Each step shows the network a batch of (view, goal view) pairs through the runtime's
normalisation, each view with its own brightness and contrast drawn (the target view was taken
at another time than the robot sees its view), half the pairs mirrored left to right with the
mirrored move (strafe-left for strafe-right, CCW for CW), and learns the expert's move by
cross-entropy. A model trained after a DAgger round starts from the one before it.
Adam with a cosine schedule; the epoch best on the held-out rooms is the one exported. The
held-out confusion matrix is the paper's measure: rows the expert's move, columns the network's.
"""

import hashlib
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from export.contracts import goal_contract, provenance
from export.goal_data import Pairs
from export.goal_models import GoalConfig, GoalNet
from export.onnx_export import ParityResult, export_checked
from profiles import Profile


@dataclass(frozen=True)
class GoalTrainOptions:
    epochs: int = 8
    batch_size: int = 32
    lr: float = 1e-3  # Adam; the paper's 1e-5 at batch 16 does not converge in these epochs
    weight_decay: float = 1e-4
    base: int = 16  # GoalConfig.base
    jitter: float = 0.15  # each view's gain is 1 +- this, and its offset +- this of full scale
    mirror: bool = True  # mirror half of each batch, with the mirrored move
    seed: int = 0


@dataclass(frozen=True)
class GoalModel:
    path: Path
    metrics: dict[str, Any]
    parity: ParityResult
    weights: dict[str, torch.Tensor]  # to start the next model from


def mirrored_moves(profile: Profile) -> np.ndarray:
    """Class index -> the class of the same move mirrored left to right: forwards the same,
    sideways and turning the other way."""
    forward, lateral = profile.steering.speed_shares
    moves = [(f, s, d) for f, s, d in zip(forward, lateral, profile.steering.classes_deg, strict=True)]
    missing = [m for m in moves if (m[0], -m[1], -m[2]) not in moves]
    if missing:
        raise ValueError(f"profile {profile.name}'s moves {missing} have no mirror image among its classes")
    return np.array([moves.index((f, -s, -d)) for f, s, d in moves])


def confusion_of(net: GoalNet, pairs: Pairs, mean: float, std: float, batch: int = 64) -> np.ndarray:
    """Rows: the expert's move; columns: the network's."""
    net.eval()
    classes = net.config.classes
    confusion = np.zeros((classes, classes), np.int64)
    with torch.no_grad():
        for start in range(0, len(pairs.labels), batch):
            index = np.arange(start, min(start + batch, len(pairs.labels)))
            views, goals = _normalised(pairs, index, mean, std)
            np.add.at(confusion, (pairs.labels[index], net(views, goals).argmax(1).numpy()), 1)
    return confusion


def _normalised(pairs: Pairs, index: np.ndarray, mean: float, std: float) -> tuple[torch.Tensor, torch.Tensor]:
    views = torch.from_numpy(pairs.views[index]).float()[:, None] / 255.0
    goals = torch.from_numpy(pairs.goals[pairs.goal_of[index]]).float()[:, None] / 255.0
    return (views - mean) / std, (goals - mean) / std


def _jittered(x: torch.Tensor, amount: float, generator: torch.Generator) -> torch.Tensor:
    """Each image's own gain and offset, in normalised units (x is already (v - mean) / std)."""
    n = x.shape[0]
    gain = 1.0 + (torch.rand(n, 1, 1, 1, generator=generator) * 2 - 1) * amount
    offset = (torch.rand(n, 1, 1, 1, generator=generator) * 2 - 1) * amount * 4  # 1 of std ~ 0.25 of full scale
    return x * gain + offset


def train_goal_model(
    train: Pairs,
    held_out: Pairs,
    profile: Profile,
    options: GoalTrainOptions,
    out: Path,
    data: dict[str, Any],
    start: dict[str, torch.Tensor] | None = None,
) -> GoalModel:
    """Train (from `start`, the weights of a model before, if given), keep the best held-out epoch,
    export out/model.onnx with its trained contract."""
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(options.seed)
    generator = torch.Generator().manual_seed(options.seed)
    config = GoalConfig(classes=len(profile.steering.classes_deg), base=options.base)
    net = GoalNet(config)
    if start is not None:
        net.load_state_dict(start)
    mirror = torch.from_numpy(mirrored_moves(profile))
    mean, std = float(train.views.mean() / 255.0), float(train.views.std() / 255.0)
    optimizer = torch.optim.Adam(net.parameters(), lr=options.lr, weight_decay=options.weight_decay)
    steps = options.epochs * -(-len(train.labels) // options.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps)
    loss_of = nn.CrossEntropyLoss()
    rng = np.random.default_rng(options.seed)
    best: tuple[float, int, dict[str, torch.Tensor], np.ndarray] | None = None
    history = []
    for epoch in range(options.epochs):
        net.train()
        order = rng.permutation(len(train.labels))
        batches = range(0, len(order), options.batch_size)
        total = 0.0
        for start in tqdm(batches, desc=f"epoch {epoch + 1}/{options.epochs}", file=sys.stderr, disable=None):
            index = order[start : start + options.batch_size]
            views, goals = _normalised(train, index, mean, std)
            views, goals = _jittered(views, options.jitter, generator), _jittered(goals, options.jitter, generator)
            labels = torch.from_numpy(train.labels[index])
            if options.mirror:
                flip = torch.rand(len(index), generator=generator) < 0.5
                views[flip], goals[flip] = views[flip].flip(-1), goals[flip].flip(-1)
                labels = torch.where(flip, mirror[labels], labels)
            loss = loss_of(net(views, goals), labels)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
            total += loss.item() * len(index)
        confusion = confusion_of(net, held_out, mean, std)
        accuracy = float(np.trace(confusion) / confusion.sum())
        loss_mean = total / len(order)
        history.append({"epoch": epoch + 1, "loss": round(loss_mean, 4), "held_out_accuracy": round(accuracy, 4)})
        print(f"epoch {epoch + 1}: loss {loss_mean:.4f}, held-out accuracy {accuracy:.4f}", file=sys.stderr)
        if best is None or accuracy > best[0]:
            best = (accuracy, epoch + 1, {k: v.clone() for k, v in net.state_dict().items()}, confusion)
    assert best is not None, "at least one epoch"
    net.load_state_dict(best[2])
    net.eval()
    metrics = {
        "held_out_accuracy": round(best[0], 4),
        "best_epoch": best[1],
        "confusion": best[3].tolist(),
        "history": history,
        "train_pairs": len(train.labels),
        "held_out_pairs": len(held_out.labels),
    }
    made = provenance(True, options.seed, options.epochs, _digest(train), metrics, {**data, "options": asdict(options)})
    path = out / "model.onnx"
    contract = goal_contract(config, profile, mean, std, made)
    _, parity = export_checked(net, (1, config.size, config.size), contract, path)
    return GoalModel(path, metrics, parity, best[2])


def _digest(pairs: Pairs) -> str:
    digest = hashlib.sha256()
    for array in (pairs.views, pairs.goals, pairs.goal_of, pairs.labels):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()
