"""rsma_iov.downlink: shapes, invariants, CLI bit-identity, errors, GIL and Ctrl-C."""

import _thread
import json
import threading
import time

import numpy as np
import pytest

import rsma_iov as ri
from rsma_iov.downlink import Status

from conftest import case_json, run_cli


def untimed(v):
    """The document without its wall-clock fields (any key containing "seconds"), recursively."""
    if isinstance(v, dict):
        return {k: untimed(x) for k, x in v.items() if "seconds" not in k}
    if isinstance(v, list):
        return [untimed(x) for x in v]
    return v


def solve(case, scheme, **kw):
    c = dict(case)
    H = c.pop("H")
    c.update(kw)
    return ri.downlink.solve_slot(H, scheme=scheme, **c)


@pytest.mark.parametrize("scheme", ["rsma", "mulp", "noma"])
def test_shapes_and_from_scratch_rates(ula_case, scheme):
    sol = solve(ula_case, scheme)
    assert isinstance(sol.status, Status) and sol.status is Status.CONVERGED and sol.feasible
    assert sol.scheme == scheme
    assert sol.private_precoders.shape == (4, 4) and sol.private_precoders.dtype == np.complex128
    assert sol.private_bps.shape == (4,)
    if scheme == "rsma":
        assert sol.common_precoder.shape == (4,)
        assert sol.common_split_bps.shape == (4,)
    if scheme == "noma":
        assert sol.common_split_bps is None
    # the unicast demands hold and the power budget holds
    assert np.all(sol.private_bps + (sol.common_split_bps if sol.common_split_bps is not None else 0) >= 1e6 * (1 - 1e-9))
    assert sol.precoders.power_w <= 10 ** (25.0 / 10) * 1e-3 * (1 + 1e-6)
    # the independent evaluator agrees with what the solver reports
    c = dict(ula_case)
    H = c.pop("H")
    rep = ri.downlink.evaluate(H, sol.precoders, scheme=scheme, **c)
    assert rep.feasible
    assert rep.multicast_bps == pytest.approx(sol.multicast_bps, rel=1e-9)
    np.testing.assert_allclose(rep.private_bps, sol.private_bps, rtol=1e-9)
    # the scalar fields (handed over without parsing the JSON) are the document's values
    doc = sol.raw
    assert sol.multicast_bps == doc["multicast_bps"] and sol.feasible == doc["feasible"]
    assert sol.status.value == doc["status"] and sol.scheme == doc["scheme"]
    for k in ("iterations", "total_iterations", "starts_tried", "starts_feasible", "solve_seconds"):
        assert getattr(sol, k) == doc[k] and type(getattr(sol, k)) is type(doc[k]), k
    assert np.array_equal(sol.private_bps, np.asarray(doc["private_bps"], dtype=float))
    if doc["common_split_bps"] is not None:
        assert np.array_equal(sol.common_split_bps, np.asarray(doc["common_split_bps"], dtype=float))
    iters = [r for r in sol.sca_log if r.get("record") != "start"]
    starts = [r for r in sol.sca_log if r.get("record") == "start"]
    assert iters and all("phase" in r for r in iters)
    # one record per start (its name, iterations, status and C0), and one per polish of a
    # converged start, named after it (solve_slot polishes, as `rsma-iov downlink solve` does)
    assert all("status" in r and "start" in r for r in starts)
    tried = [r["start"] for r in starts if not r["start"].startswith("polish(")]
    polished = [r["start"][len("polish("):-1] for r in starts if r["start"].startswith("polish(")]
    assert len(tried) == sol.starts_tried and sol.starts_tried >= 1
    assert polished and all(p in tried for p in polished), (tried, polished)


def test_rsma_never_below_mulp_and_monotone_in_power(ula_case):
    c0 = {}
    for p in (15.0, 25.0):
        for s in ("rsma", "mulp"):
            c0[s, p] = solve(ula_case, s, power_dbm=p).multicast_bps
    for p in (15.0, 25.0):
        assert c0["rsma", p] >= c0["mulp", p] * (1 - 1e-9)
    assert c0["rsma", 25.0] > c0["rsma", 15.0]


@pytest.mark.parametrize("scheme", ["rsma", "mulp", "noma"])
def test_bit_identical_to_cli(ula_case, scheme, cli, tmp_path):
    case = tmp_path / "case.json"
    case.write_text(case_json(ula_case, scheme))
    doc = json.loads(run_cli(cli, "downlink", "solve", "--input", str(case)).stdout)
    sol = solve(ula_case, scheme)
    assert untimed(sol.raw) == untimed(doc)  # every float equal bit for bit (JSON round-trips exactly)
    private = np.array([[complex(*z) for z in row] for row in doc["precoders"]["private"]])
    assert np.array_equal(sol.private_precoders, private)
    assert sol.multicast_bps == doc["multicast_bps"]
    if doc["precoders"]["common"] is not None:
        common = np.array([complex(*z) for z in doc["precoders"]["common"]])
        assert np.array_equal(sol.common_precoder, common)


def test_infeasible_slot_has_a_status_not_a_number(ula_case):
    sol = solve(ula_case, "mulp", unicast_min_bps=np.full(4, 5e9))
    assert sol.status is Status.INFEASIBLE and sol.status == "infeasible"
    assert not sol.feasible
    assert sol.multicast_bps is None and sol.private_precoders is None and sol.precoders is None


def test_csit_error_costs_rate(ula_case):
    perfect = solve(ula_case, "rsma").multicast_bps
    noisy = solve(ula_case, "rsma", csit_error=np.full(4, 0.05)).multicast_bps
    assert noisy < perfect


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(scheme="rsmaa"), "scheme"),
        (dict(unicast_min_bps=np.full(3, 1e6)), "unicast_min_bps"),
        (dict(unicast_min_bps=np.full(4, -1.0)), "unicast_min_bps"),
        (dict(power_dbm=float("nan")), "power_dbm"),
        (dict(bandwidth_hz=0.0), "bandwidth_hz"),
        (dict(csit_error=np.full(4, 2.0)), "csit_error"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(ula_case, change, field):
    c = dict(ula_case)
    H = c.pop("H")
    scheme = change.pop("scheme", "rsma")
    c.update(change)
    with pytest.raises(ri.InputError) as e:
        ri.downlink.solve_slot(H, scheme=scheme, **c)
    assert isinstance(e.value, ValueError)
    assert e.value.field.startswith(field), (e.value.field, str(e.value))
    assert field in str(e.value)


def test_bad_channel_entries(ula_case):
    c = dict(ula_case)
    H = c.pop("H").copy()
    H[2, 1] = np.nan
    with pytest.raises(ValueError) as e:
        ri.downlink.solve_slot(H, scheme="rsma", **c)
    assert "channels" in e.value.field
    with pytest.raises(ValueError):
        ri.downlink.solve_slot(H[0], scheme="rsma", **c)  # 1-D


def test_channels_models():
    pos = np.array([[-10.0, 0.0], [-20.0, 2.0]])
    paper = ri.downlink.channels(pos, model="paper", antennas=3, mu=2.0)
    assert paper.shape == (2, 3)
    np.testing.assert_allclose(paper, np.array([[1e-2] * 3, [1 / (np.hypot(20, 2) ** 2)] * 3]), rtol=1e-12)
    ula = ri.downlink.channels(pos, model="ula-los", antennas=3, mu=2.0)
    np.testing.assert_allclose(np.abs(ula), np.abs(paper), rtol=1e-12)
    r1 = ri.downlink.channels(pos, model="rician", antennas=3, k_factor=10.0, seed=3)
    r2 = ri.downlink.channels(pos, model="rician", antennas=3, k_factor=10.0, seed=3)
    assert np.array_equal(r1, r2)
    with pytest.raises(ValueError) as e:
        ri.downlink.channels(pos, model="nope", antennas=3)
    assert e.value.field == "model"
    with pytest.raises(ValueError) as e:
        ri.downlink.channels(pos, model="paper", antennas=0)
    assert e.value.field == "antennas"


def latency_slots(case, n):
    # followers slowly drifting back: a different channel in every slot
    out = []
    for t in range(n):
        pos = np.array([[-10.0 - 0.01 * t, 0.0], [-20.0, 3.5], [-30.0, -3.5], [-40.0 + 0.01 * t, 0.0]])
        out.append({"channels": ri.downlink.channels(pos, model="ula-los", antennas=4, mu=2.0)})
    return out


def test_latency_matches_cli(ula_case, cli, tmp_path):
    slots = latency_slots(ula_case, 6)
    kw = dict(power_dbm=25.0, bandwidth_hz=5e6, noise_psd_dbm_hz=-174.0, unicast_min_bps=1e6)
    res = ri.downlink.latency(slots, model_bits=2e5, dt=0.05, scheme="rsma", **kw)
    assert res.latency_slots is not None and 1 <= res.latency_slots <= 6
    assert res.delivered_bits >= 2e5
    assert len(res.slots) == 6 and all(isinstance(s.status, Status) for s in res.slots)
    doc = {
        "scheme": "rsma",
        "dt": 0.05,
        "model_bits": 2e5,
        "slots": [
            {
                "bandwidth_hz": 5e6,
                "noise_psd_dbm_hz": -174.0,
                "power_dbm": 25.0,
                "unicast_min_bps": [1e6] * 4,
                "channels": [[[z.real, z.imag] for z in row] for row in s["channels"]],
            }
            for s in slots
        ],
    }
    f = tmp_path / "seq.json"
    f.write_text(json.dumps(doc))
    out = json.loads(run_cli(cli, "downlink", "latency", "--input", str(f)).stdout)
    assert untimed(res.raw) == untimed(out)


def test_latency_names_the_slot_in_errors(ula_case):
    slots = latency_slots(ula_case, 3)
    slots[1] = dict(slots[1], unicast_min_bps=[1e6, 1e6])
    with pytest.raises(ValueError) as e:
        ri.downlink.latency(slots, model_bits=1e5, dt=0.05, power_dbm=25.0, bandwidth_hz=5e6, noise_psd_dbm_hz=-174.0, unicast_min_bps=1e6)
    assert e.value.field.startswith("slots[1].unicast_min_bps")


def long_latency_call(case):
    # every slot is needed (the model is never delivered): the planner solves all of them
    slots = latency_slots(case, 400)
    return ri.downlink.latency(
        slots, model_bits=1e15, dt=0.05, scheme="noma", power_dbm=25.0, bandwidth_hz=5e6, noise_psd_dbm_hz=-174.0, unicast_min_bps=1e6
    )


def test_gil_is_released_during_a_solve(ula_case):
    counts = []
    stop = threading.Event()
    started = threading.Event()

    def spin():
        n = 0
        started.set()
        while not stop.is_set():
            n += 1
            counts.append(n) if n % 1000 == 0 else None

    t = threading.Thread(target=spin)
    t.start()
    started.wait()
    before = len(counts)
    res = long_latency_call(ula_case)
    during = len(counts) - before
    stop.set()
    t.join()
    assert res.latency_slots is None
    # with the GIL held by the solve the other thread could not have advanced at all
    assert during >= 10, during


def test_ctrl_c_raises_keyboard_interrupt(ula_case):
    timer = threading.Timer(0.05, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            long_latency_call(ula_case)
    finally:
        timer.cancel()
    # the planner checks a stop flag before every slot solve: the call returned only after its
    # worker had stopped, so none is left running (before the flag, the worker went on solving
    # the remaining slots in the background)
    assert ri._native.active_workers() == 0
    # the module still works afterwards
    assert solve(ula_case, "mulp").feasible


# --- evaluate() on the user's own precoders: closed forms (eqs 6-9 and NOMA's SIC) ------------

W, N0 = 1e6, -174.0
SIGMA2 = 10 ** (N0 / 10) * 1e-3 * W  # noise power (W) over the band


def own(scheme, H, common, private, rth, **kw):
    return ri.downlink.evaluate(
        H, ri.downlink.Precoders(common, np.asarray(private, dtype=complex)), scheme=scheme,
        power_dbm=30.0, bandwidth_hz=W, noise_psd_dbm_hz=N0, unicast_min_bps=rth, **kw,
    )


def test_evaluate_orthogonal_channels_closed_form():
    # h_1 = a e^{j0.3} e_1, h_2 = b e^{-j1.1} e_2: private streams along e_k do not interfere,
    # so R^p_k = W log2(1 + |h_k^H p_k|^2 / sigma^2) (eq 9) whatever the phases, and the common
    # stream sees its own user's private stream as interference (eq 6 -> eq 8).
    a, b = 1e-6, 2e-6
    H = np.array([[a * np.exp(0.3j), 0], [0, b * np.exp(-1.1j)]])
    p1, p2, pc = 0.05, 0.02, 0.3
    private = [[np.sqrt(p1) * np.exp(0.7j), 0], [0, np.sqrt(p2) * 1j]]
    common = np.sqrt(pc / 2) * np.array([1.0, np.exp(2.0j)])
    rp = W * np.log2(1 + np.array([a**2 * p1, b**2 * p2]) / SIGMA2)
    rc = W * np.log2(1 + np.array([a**2, b**2]) * pc / 2 / (np.array([a**2 * p1, b**2 * p2]) + SIGMA2))
    # user 1's demand is met by its private stream, user 2's needs 0.4 Mbit/s of the common one
    rth = np.array([rp[0] - 1e5, rp[1] + 4e5])

    rs = own("rsma", H, common, private, rth)
    np.testing.assert_allclose(rs.private_bps, rp, rtol=1e-12)
    np.testing.assert_allclose(rs.common_per_user_bps, rc, rtol=1e-12)
    assert rs.common_rate_bps == pytest.approx(rc.min(), rel=1e-12)
    np.testing.assert_allclose(rs.common_split_bps, [0.0, 4e5], rtol=1e-9, atol=1e-6)
    assert rs.multicast_bps == pytest.approx(rc.min() - 4e5, rel=1e-12)
    assert rs.feasible and rs.decoding_order is None

    # MU-LP: no split; the demand of user 2 is not met by its private stream -> infeasible
    mu = own("mulp", H, common, private, rth)
    assert mu.multicast_bps == pytest.approx(rc.min(), rel=1e-12)
    np.testing.assert_allclose(mu.common_split_bps, [0.0, 0.0])
    assert not mu.feasible
    assert own("mulp", H, common, private, rp * (1 - 1e-9)).feasible

    # RS with demands the common stream cannot carry: C0 < 0 and infeasible
    big = own("rsma", H, common, private, rp + rc.min())
    assert big.multicast_bps < 0 and not big.feasible


def test_evaluate_noma_degraded_broadcast_closed_form():
    # one antenna, |h_1| < |h_2|: SIC order (1, 2); user 1's stream is decoded by both users
    # with user 2's stream as interference (its rate is the smaller of the two), user 2 decodes
    # its own after cancelling user 1's: R_2 = W log2(1 + |h_2|^2 P_2 / sigma^2).
    a, b = 1e-6, 3e-6
    H = np.array([[a], [b * 1j]])
    p1, p2 = 0.2, 0.01
    r1 = W * min(np.log2(1 + g**2 * p1 / (g**2 * p2 + SIGMA2)) for g in (a, b))
    r2 = W * np.log2(1 + b**2 * p2 / SIGMA2)
    rth = np.array([1e6, 2e6])
    rep = own("noma", H, None, [[np.sqrt(p1)], [np.sqrt(p2)]], rth)
    assert rep.decoding_order == [0, 1]
    np.testing.assert_allclose(rep.private_bps, [r1, r2], rtol=1e-12)
    assert rep.multicast_bps == pytest.approx(min(r1 - 1e6, r2 - 2e6), rel=1e-12)
    assert rep.feasible == (min(r1 - 1e6, r2 - 2e6) >= 0)
    assert rep.common_rate_bps is None and rep.common_split_bps is None


def test_evaluate_csit_error_is_extra_noise():
    # eq 12: an error variance s_k adds s_k (||p_c||^2 + sum ||p_i||^2) to the common stream's
    # noise and s_k sum ||p_i||^2 to the private one's; the rates fall, the perfect case is s = 0.
    H = np.array([[1e-6, 0], [0, 2e-6]])
    private = [[np.sqrt(0.05), 0], [0, np.sqrt(0.02)]]
    common = np.sqrt(0.15) * np.ones(2)
    perfect = own("rsma", H, common, private, [1e5, 1e5])
    zero = own("rsma", H, common, private, [1e5, 1e5], csit_error=np.zeros(2))
    noisy = own("rsma", H, common, private, [1e5, 1e5], csit_error=np.full(2, 0.05))
    np.testing.assert_array_equal(zero.private_bps, perfect.private_bps)
    assert np.all(noisy.private_bps < perfect.private_bps)
    assert np.all(noisy.common_per_user_bps < perfect.common_per_user_bps)


def test_evaluate_bad_precoders_name_the_field():
    H = np.array([[1e-6, 0], [0, 2e-6]])
    with pytest.raises(ri.InputError) as e:  # RS needs a common precoder
        own("rsma", H, None, [[0.1, 0], [0, 0.1]], [1e5, 1e5])
    assert e.value.field == "precoders.common"
    with pytest.raises(ri.InputError) as e:  # three private precoders for two users
        own("rsma", H, np.ones(2), [[0.1, 0], [0, 0.1], [0.1, 0.1]], [1e5, 1e5])
    assert e.value.field.startswith("precoders.private")
    with pytest.raises(ri.InputError) as e:  # common precoder of the wrong length
        own("mulp", H, np.ones(3), [[0.1, 0], [0, 0.1]], [1e5, 1e5])
    assert e.value.field == "precoders.common"
