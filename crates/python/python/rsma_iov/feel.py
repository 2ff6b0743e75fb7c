"""Federated edge learning (paper eqs 1-3): the FedAvg CNN trained across the followers.

Training runs in the Rust crate ``rsma-learning`` (burn); it checkpoints into ``out`` and a call
with the same arguments resumes from the checkpoint.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, List, Optional, Union

from . import _native

__all__ = ["train"]


def train(
    data: Union[str, "os.PathLike[str]"] = "data/mnist",
    *,
    vehicles: int = 3,
    rounds: int = 50,
    algorithm: str = "fedsgd",
    split: str = "iid",
    seed: int = 7,
    out: Union[str, "os.PathLike[str]"],
    eval_every: int = 10,
    lr: Optional[float] = None,
    batch_size: Optional[int] = None,
    eval_images: Optional[int] = None,
    progress: Optional[Callable[[str], Any]] = None,
) -> List[dict]:
    """Train the CNN by federated learning (the ``[feel]`` part of a run configuration).

    Args:
        data: directory with the four MNIST-format IDX files (``train-images-idx3-ubyte``...).
        vehicles: followers K taking part (the platoon has K + 1 vehicles).
        rounds: communication rounds.
        algorithm: "fedsgd" (eqs 1-3) or "fedavg" (one local epoch).
        split: "iid" or "dirichlet:<alpha>" (non-IID shards).
        seed: seed of shards, mini-batches and initialisation.
        out: checkpoint directory; rerunning with the same arguments resumes.
        eval_every: evaluate on the validation and test sets every this many rounds (and
            after the last round); also the checkpoint period.
        lr: step size eta of eq 3 (default: ``feel.lr`` of ``examples/default.toml``).
        batch_size: each follower's mini-batch size B of eq 1 (default: ``feel.batch_size``).
        eval_images: evaluate the rounds before the last on the first this many validation and
            test images (0 = all; default: ``feel.eval_images``); the last round uses all.
        progress: callable receiving one line per round; default: ``logging`` ("rsma_iov").

    Returns:
        One dict per round: ``round``, ``train_loss``, ``val_acc``, ``test_acc``... (``None``
        where not evaluated in that round).

    Raises:
        InputError: a bad value (``.field`` is the configuration key, e.g. ``feel.algorithm``).
        SolverError: missing data or a training failure.
        KeyboardInterrupt: on Ctrl-C. Training stops after the round in progress, which is
            checkpointed (atomically: ``out`` never holds a half-written file), and only then
            does the call raise, so no worker keeps running. The next call with the same
            arguments resumes from the checkpoint and ends with the same model and metrics as
            an uninterrupted run. A second Ctrl-C while it stops raises at once.
    """
    from . import _progress_sink

    config = {
        "seed": int(seed),
        "scenario": {"vehicles": int(vehicles) + 1},
        "feel": {
            "enabled": True,
            "data": os.fspath(data),
            "rounds": int(rounds),
            "algorithm": algorithm,
            "split": split,
        },
    }
    for key, value in (("lr", lr), ("batch_size", batch_size), ("eval_images", eval_images)):
        if value is not None:
            config["feel"][key] = value
    text = _native.feel_train(json.dumps(config), os.fspath(out), int(eval_every), _progress_sink(progress))
    return json.loads(text)
