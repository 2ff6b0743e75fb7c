"""rsma_iov.platoon and rsma_iov.run: shapes, the CLI's bit-identical trajectory, config errors."""

import numpy as np
import pytest

import rsma_iov as ri

from conftest import run_cli


def test_platoon_columns_and_cli_identity(cli, tmp_path):
    traj = ri.platoon.simulate("s1", vehicles=3, steps=10)
    cols = traj.columns
    assert set(cols) >= {"t", "vehicle", "x", "y", "heading", "velocity", "acceleration", "steering"}
    assert all(len(c) == 3 * 11 for c in cols.values())  # 3 vehicles, steps 0..10
    assert traj.vehicle(0)["x"].shape == (11,)
    assert traj.summary["vehicles"] == 3
    run_cli(cli, "platoon", "simulate", "--scenario", "s1", "--vehicles", "3", "--steps", "10",
            "--no-time-limit", "--no-plots", "--out", str(tmp_path))
    data = np.genfromtxt(tmp_path / "trajectory.csv", delimiter=",", names=True, dtype=float)
    for name in ("x", "y", "heading", "velocity"):
        assert np.array_equal(cols[name], data[name]), name


def test_platoon_bad_input():
    with pytest.raises(ValueError):
        ri.platoon.simulate("s9", vehicles=3)
    with pytest.raises(ValueError):
        ri.platoon.simulate("s1", vehicles=3, weather="snow")


def test_ctrl_c_stops_a_platoon_simulation():
    import _thread
    import threading
    import time

    timer = threading.Timer(0.3, _thread.interrupt_main)
    t0 = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            ri.platoon.simulate("s1", vehicles=6, steps=2000)  # minutes uninterrupted
    finally:
        timer.cancel()
    # the closed loop checks a stop flag before every NMPC step: the call returned only after
    # its worker had stopped, within a few steps of the Ctrl-C
    assert ri._native.active_workers() == 0
    assert time.monotonic() - t0 < 30.0


def test_run_summary_and_config_errors():
    res = ri.run(config={"feel": {"enabled": False}, "scenario": {"vehicles": 3, "steps": 10},
                         "bcd": {"max_iterations": 1}, "downlink": {"schemes": ["mulp"]}})
    assert isinstance(res, dict) and res
    with pytest.raises(ri.InputError) as e:
        ri.run(config={"scenario": {"vehicles": 11}})
    assert e.value.field == "scenario.vehicles"
    with pytest.raises(ri.InputError):
        ri.run(config={"scenario": {"vehicless": 3}})


# --- Ctrl-C in a coupled run: the worker stops (RunProgress::stop_requested), nothing written --

import _thread
import os

from conftest import write_idx_dir

QUICK = {"feel": {"enabled": False}, "scenario": {"vehicles": 3, "steps": 20},
         "bcd": {"max_iterations": 3}, "downlink": {"schemes": ["mulp"]}}


def interrupt_at(needle):
    def cb(text):
        if needle in text:
            _thread.interrupt_main()  # Ctrl-C
    return cb


def test_ctrl_c_during_the_bcd_stops_the_run_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        ri.run(config=QUICK, out=out, progress=interrupt_at("BCD iteration 0"))
    assert ri._native.active_workers() == 0  # returned after the worker stopped
    assert not out.exists() or not any(out.iterdir())
    # the same run uninterrupted goes on past iteration 0 (crates/system/tests/stop.rs shows the
    # stop ends it before iteration 1) and writes its outputs
    lines = []
    res = ri.run(config=QUICK, out=out, progress=lines.append)
    assert any("BCD iteration 1" in l for l in lines), lines
    assert (out / "summary.json").exists() and res


def test_ctrl_c_during_feel_training_of_a_run_keeps_only_the_checkpoint(tmp_path):
    data = write_idx_dir(tmp_path / "idx", 120, 30)
    cfg = dict(QUICK, bcd={"max_iterations": 1},
               feel={"enabled": True, "data": str(data), "rounds": 100000, "eval_every": 1,
                     "eval_images": 0, "lr": 0.1, "batch_size": 8})
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        ri.run(config=cfg, out=out, progress=interrupt_at("feel: round 2/"))
    assert ri._native.active_workers() == 0
    # no result files (no summary.json, CSVs or figures), only the complete FEEL checkpoint
    assert sorted(os.listdir(out)) == ["feel_training"]
    assert sorted(os.listdir(out / "feel_training")) == ["checkpoint.bin", "metrics.csv"]
    rounds = (out / "feel_training" / "metrics.csv").read_text().strip().splitlines()[1:]
    assert 2 <= len(rounds) < 1000, len(rounds)


def test_run_checks_the_feel_data_before_the_bcd(tmp_path):
    lines = []
    cfg = dict(QUICK, feel={"enabled": True, "data": str(tmp_path / "missing")})
    with pytest.raises(ri.InputError) as e:
        ri.run(config=cfg, out=tmp_path / "out", progress=lines.append)
    assert e.value.field == "feel.data" and "fetch-data" in str(e.value)
    assert lines == []  # failed before any solve


def test_run_removes_a_stale_feel_checkpoint_before_the_bcd_and_records_provenance(tmp_path):
    import json
    import warnings

    data = write_idx_dir(tmp_path / "idx", 120, 30)
    feel = {"enabled": True, "data": str(data), "rounds": 2, "eval_every": 1,
            "eval_images": 0, "lr": 0.1, "batch_size": 8}
    out = tmp_path / "run"
    ri.run(config=dict(QUICK, bcd={"max_iterations": 1}, feel=feel), out=out)
    (out / "trajectory_noma.csv").write_text("an earlier run's file\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same settings: resumed, no warning
        ri.run(config=dict(QUICK, bcd={"max_iterations": 1}, feel=feel), out=out)
    assert not (out / "trajectory_noma.csv").exists()  # this run has no NOMA
    # other settings (lr): the checkpoint is stale, removed before the BCD, with a warning
    lines = []
    with pytest.warns(UserWarning, match="starts afresh") as rec:
        res = ri.run(config=dict(QUICK, bcd={"max_iterations": 1}, feel=dict(feel, lr=0.05)),
                     out=out, progress=lines.append)
    assert len(rec) == 1 and lines, (rec, lines)
    rows = (out / "feel_training" / "metrics.csv").read_text().strip().splitlines()[1:]
    assert len(rows) == 2, rows  # trained afresh: rounds 1 and 2 of the new settings
    summary = json.loads((out / "summary.json").read_text())
    p = summary["provenance"]
    assert p["config_digest"] and p["start_time"] <= p["end_time"] and p["command_line"]
    assert res["provenance"] == p
