"""rsma_iov.feel.train: the CLI's metrics bit for bit, resume, and Ctrl-C stopping the worker."""

import _thread
import csv
import math
import os
import signal
import threading

import pytest

import rsma_iov as ri

from conftest import run_cli

# FedSGD (eqs 1-3) over 3 followers, mini-batches of 8, evaluated on the whole (tiny) sets
KW = dict(vehicles=3, seed=3, eval_every=2, lr=0.1, batch_size=8, eval_images=0)
METRIC_COLUMNS = ("round", "train_loss", "val_loss", "val_acc", "test_loss", "test_acc")


def metrics_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def as_number(text):
    return None if text == "" else float(text)


def interrupt_on(prefix, seen=None):
    """A progress callback that presses Ctrl-C (SIGINT to the main thread) at the first line
    starting with `prefix`; it records the lines in `seen`."""

    def cb(text):
        if seen is not None:
            seen.append(text)
        if text.startswith(prefix):
            _thread.interrupt_main()

    return cb


def test_train_matches_the_cli_and_resumes(idx_data, cli, tmp_path):
    rows = ri.feel.train(idx_data, rounds=6, out=tmp_path / "py", **KW)
    assert [r["round"] for r in rows] == [1, 2, 3, 4, 5, 6]
    assert [r["round"] for r in rows if r["test_acc"] is not None] == [2, 4, 6]
    assert all(math.isfinite(r["train_loss"]) for r in rows)
    assert all(0.0 <= r[k] <= 1.0 for r in rows for k in ("val_acc", "test_acc") if r[k] is not None)

    # the same training through `rsma-iov feel train`: every metric equal bit for bit
    run_cli(cli, "feel", "train", "--data", str(idx_data), "--vehicles", "3", "--rounds", "6", "--seed", "3",
            "--eval-every", "2", "--lr", "0.1", "--batch", "8", "--out", str(tmp_path / "cli"))
    ours, theirs = metrics_csv(tmp_path / "py" / "metrics.csv"), metrics_csv(tmp_path / "cli" / "metrics.csv")
    assert [{k: r[k] for k in METRIC_COLUMNS} for r in ours] == [{k: r[k] for k in METRIC_COLUMNS} for r in theirs]
    # and what train() returned is what it wrote
    for r, c in zip(rows, ours):
        assert all(r[k] == as_number(c[k]) for k in METRIC_COLUMNS if k != "round"), (r, c)

    # a second call with the same arguments resumes from the complete checkpoint: same rows
    again = ri.feel.train(idx_data, rounds=6, out=tmp_path / "py", **KW)
    assert again == rows


def test_train_bad_input():
    with pytest.raises(ri.InputError) as e:
        ri.feel.train("data/mnist", algorithm="adam", out="/tmp/unused")
    assert e.value.field == "feel.algorithm"
    with pytest.raises(ri.InputError) as e:
        ri.feel.train("data/mnist", out="/tmp/unused", eval_every=0)
    assert e.value.field == "eval_every"
    with pytest.raises(ri.SolverError, match="feel.data"):
        ri.feel.train("/nonexistent/idx", out="/tmp/unused")


def test_ctrl_c_stops_training_after_a_checkpointed_round_and_the_rerun_resumes(idx_data, tmp_path):
    out = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        ri.feel.train(idx_data, rounds=100000, out=out, progress=interrupt_on("feel: round 3/"), **KW)
    # the call returned only after its worker stopped
    assert ri._native.active_workers() == 0
    # only complete files: the checkpoint and the metrics of the rounds it holds, no .tmp
    assert sorted(os.listdir(out)) == ["checkpoint.bin", "metrics.csv"]
    done = metrics_csv(out / "metrics.csv")
    stopped_at = int(done[-1]["round"])
    assert [int(r["round"]) for r in done] == list(range(1, stopped_at + 1))
    # stopped after the round in progress when Ctrl-C came, far from the 10^6 rounds asked for
    assert 3 <= stopped_at < 1000, stopped_at

    # rerun: resumes after the checkpoint and ends exactly as an uninterrupted run does
    n = stopped_at + 2
    resumed = ri.feel.train(idx_data, rounds=n, out=out, **KW)
    fresh = ri.feel.train(idx_data, rounds=n, out=tmp_path / "fresh", **KW)
    assert resumed == fresh
    assert len(resumed) == n


def test_sigint_from_a_timer_during_training(idx_data, tmp_path):
    # a real SIGINT to the process (as a terminal's Ctrl-C), at an arbitrary moment
    out = tmp_path / "sigint"
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            ri.feel.train(idx_data, rounds=100000, out=out, **KW)
    finally:
        timer.cancel()
    assert ri._native.active_workers() == 0
    names = sorted(os.listdir(out))
    assert names == ["checkpoint.bin", "metrics.csv"], names
    stopped_at = int(metrics_csv(out / "metrics.csv")[-1]["round"])
    # the module works afterwards, and the checkpoint resumes
    rows = ri.feel.train(idx_data, rounds=stopped_at + 1, out=out, **KW)
    assert [r["round"] for r in rows] == list(range(1, stopped_at + 2))
