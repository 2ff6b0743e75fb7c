"""Check a `solve_slot` result against CVXPY in the same process (optional dependency).

    .venv/bin/pip install cvxpy && .venv/bin/python examples/python/cvxpy_check.py

Checks on one K = 4, M = 4 ULA line-of-sight slot:

1. rates from scratch in NumPy (eqs 6-9, perfect CSIT): the common rates R^c_k and private rates
   R^p_k of the returned precoders must equal what the solver reports (no CVXPY needed);
2. the rate split (eq 19d): with the precoders fixed, maximising C0 = min_k R^c_k - sum_k C_k
   subject to C_k + R^p_k >= R^th_k, C_k >= 0 is a linear program; CVXPY's optimum must equal
   the solver's C0;
3. an upper bound: every precoder design has a common SINR at most the max-min multicast SNR
   of the semidefinite relaxation max t s.t. h_k^H X h_k >= t sigma^2, tr X <= P, X >= 0
   (private streams only add interference), so C0 <= B log2(1 + t*). CVXPY solves the SDP,
   with Clarabel, scaled to numbers near 1 (unscaled, with SNRs ~1e9, CVXPY 1.9.3's default SCS
   called the problem unbounded).

Without CVXPY the script says so and exits 0 after check 1.
"""

import sys

import numpy as np

import rsma_iov as ri


def main():
    pos = np.array([[-10.0, 0.0], [-20.0, 3.5], [-30.0, -3.5], [-40.0, 0.0]])
    H = ri.downlink.channels(pos, model="ula-los", antennas=4, mu=2.0)
    B, N0, P, rth = 5e6, -174.0, 25.0, np.full(4, 1e6)
    sol = ri.downlink.solve_slot(H, scheme="rsma", power_dbm=P, bandwidth_hz=B, noise_psd_dbm_hz=N0, unicast_min_bps=rth)
    if not sol.feasible:
        print(f"slot is {sol.status.value}: nothing to check")
        return 1
    sigma2 = 10 ** (N0 / 10) * 1e-3 * B
    p_w = 10 ** (P / 10) * 1e-3
    c, Pp = sol.common_precoder, sol.private_precoders
    gain = lambda h, v: abs(np.vdot(h, v)) ** 2  # |h^H v|^2  # noqa: E731
    rc, rp = np.zeros(4), np.zeros(4)
    for k in range(4):
        g = np.array([gain(H[k], Pp[j]) for j in range(4)])
        rc[k] = B * np.log2(1 + gain(H[k], c) / (g.sum() + sigma2))
        rp[k] = B * np.log2(1 + g[k] / (g.sum() - g[k] + sigma2))
    err = max(np.max(np.abs(rp - sol.private_bps) / rp), abs(rc.min() - sol.common_rate_bps) / rc.min())
    print(f"1. private rates and common rate min_k R^c_k, NumPy vs Rust: max relative difference {err:.1e}")
    ok = err < 1e-9
    try:
        import cvxpy as cp
    except ImportError:
        print("CVXPY is not installed: checks 2 and 3 are skipped (pip install cvxpy)")
        return 0 if ok else 1
    Ck = cp.Variable(4, nonneg=True)
    lp = cp.Problem(cp.Maximize(rc.min() - cp.sum(Ck)), [Ck + rp >= rth])
    lp.solve()
    rel = abs(lp.value - sol.multicast_bps) / sol.multicast_bps
    print(f"2. C0: Rust {sol.multicast_bps / 1e6:.6f} Mbit/s, CVXPY split LP {lp.value / 1e6:.6f} Mbit/s ({lp.status}, {lp.solver_stats.solver_name}), relative difference {rel:.1e}")
    ok &= rel < 1e-6
    # Scaled so the solver sees numbers near 1: X = P Y (tr Y <= 1) and SNRs in units of the
    # largest single-user SNR s = P max_k ||h_k||^2 / sigma^2 (~1e9 here, too far from 1 for a
    # conic solver's tolerances when left unscaled).
    s = p_w * max(np.linalg.norm(h) ** 2 for h in H) / sigma2
    G = H * np.sqrt(p_w / sigma2 / s)
    Y = cp.Variable((4, 4), hermitian=True)
    t = cp.Variable()
    cons = [Y >> 0, cp.real(cp.trace(Y)) <= 1]
    cons += [cp.real(np.conj(G[k]) @ Y @ G[k]) >= t for k in range(4)]
    sdp = cp.Problem(cp.Maximize(t), cons)
    sdp.solve(solver=cp.CLARABEL if "CLARABEL" in cp.installed_solvers() else None)
    if t.value is None or sdp.status != cp.OPTIMAL:
        print(f"3. the multicast SDR was not solved ({sdp.status}, solver {sdp.solver_stats.solver_name})")
        ok = False
    else:
        bound = B * np.log2(1 + t.value * s)
        print(f"3. C0 {sol.multicast_bps / 1e6:.3f} Mbit/s <= multicast SDR bound {bound / 1e6:.3f} Mbit/s ({sdp.status}, {sdp.solver_stats.solver_name})")
        ok &= sol.multicast_bps <= bound * (1 + 1e-6)
    print("all checks agree" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
