#!/usr/bin/env python3
"""Side-by-side comparison: the Rust NMPC (rsma-iov platoon simulate) against CasADi + IPOPT
(MUMPS) solving the same NLP of eq 31 in the same closed loop, in one run.

The CasADi side is what a user would otherwise write: multiple shooting, exact Hessian by
algorithmic differentiation, the same cost, bounds, road-corner constraints and separating-
hyperplane collision constraints (spec/platoon-scenarios.md; docs/model/platoon.md), built once
with parameters and re-solved every step from the shifted previous solution. It keeps *all*
vehicle pairs and vehicle-region pairs at every stage (the Rust side prunes pairs that cannot
come close and checks the pruned ones exactly afterwards; its test suite shows pruning does not
change the trajectory), so both solve the same optimisation problem.

Reported: per-step CPU time (process time) of each side, median / p95 / max and the median of
the per-step ratios, and the closed-loop objective J of both trajectories (computed here by one
formula for both, and cross-checked against the Rust summary).

Usage (see README.md next to this file): compare.py --rust-out DIR --scenario s1 --vehicles 4
"""
import argparse
import json
import math
import os
import sys
import time

import casadi as ca
import numpy as np

DT = 0.05
L, W, LF, LR = 4.5, 1.8, 2.25, 2.25
LANES = [0.0, 3.7, 7.4]
LANE_W = 3.7
Y_MIN, Y_MAX = -1.85, 9.25
V_REF, GAP_REF, T_X = 15.0, 8.0, 5.0
QZ = [1.0, 100.0, 1.0, 0.1]
QU = [1.0, 1.0]
QDU = [1.0, 1.0]
A_BOX, DA, D_BOX, DD = 4.0, 1.0, 0.3, 0.2 * DT
V_BOX = (0.0, 19.0)
D_MIN = 0.3


def sigma(s):
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 * (1 - 2 * s + s * s)


def scenario(name, k_total):
    z0 = [[-10.0 * k, LANES[k % 3], 0.0, 15.0] for k in range(k_total)]
    if name == "s1":
        regions = [[(60.0, 1.85), (100.0, 1.85), (100.0, 9.25), (60.0, 9.25)]]
        target = 0.0
    else:
        # Zone x in [70, 150]: outside the centre lane is forbidden (docs/model/platoon.md).
        regions = [[(70.0, -1.85), (150.0, -1.85), (150.0, 1.85), (70.0, 1.85)],
                   [(70.0, 5.55), (150.0, 5.55), (150.0, 9.25), (70.0, 9.25)]]
        target = 3.7
    return z0, regions, target


def reference(z0, target, k, t):
    slot = L + GAP_REF
    start = z0[k][0] - z0[0][0]
    final = -slot * k
    sx, _ = sigma(t / T_X)
    x = z0[0][0] + V_REF * t + start + (final - start) * sx
    dy = target - z0[k][1]
    if abs(dy) < 1e-12:
        y, ydot = z0[k][1], 0.0
    else:
        tk = 3.0 * (abs(dy) / LANE_W) ** (1.0 / 3.0)
        sy, dsy = sigma(t / tk)
        y, ydot = z0[k][1] + dy * sy, dy * dsy / tk
    return [x, y, math.atan(ydot / V_REF), V_REF]


def f_model(z, u):
    beta = ca.atan(ca.tan(u[1]) * LR / (LF + LR))
    return ca.vertcat(
        z[0] + DT * z[3] * ca.cos(z[2] + beta),
        z[1] + DT * z[3] * ca.sin(z[2] + beta),
        z[2] + DT * z[3] * ca.cos(beta) * ca.tan(u[1]) / (LF + LR),
        z[3] + DT * u[0],
    )


def f_num(z, u):
    beta = math.atan(math.tan(u[1]) * LR / (LF + LR))
    return [
        z[0] + DT * z[3] * math.cos(z[2] + beta),
        z[1] + DT * z[3] * math.sin(z[2] + beta),
        z[2] + DT * z[3] * math.cos(beta) * math.tan(u[1]) / (LF + LR),
        z[3] + DT * u[0],
    ]


CORNERS = [(-L / 2, -W / 2), (L / 2, -W / 2), (L / 2, W / 2), (-L / 2, W / 2)]


def build(k_tot, n, regions):
    """The NLP with parameters p = [z0 (4K), u_prev (2K), refs (4KN)]."""
    U = [ca.SX.sym(f"u{k}", 2, n) for k in range(k_tot)]
    Z = [ca.SX.sym(f"z{k}", 4, n) for k in range(k_tot)]
    terms = [(("v", a, b), i) for i in range(n) for a in range(k_tot) for b in range(a + 1, k_tot)]
    terms += [(("r", v, r), i) for i in range(n) for v in range(k_tot) for r in range(len(regions))]
    S = ca.SX.sym("sep", 2, len(terms)) if terms else ca.SX.zeros(2, 0)
    p_z0 = ca.SX.sym("z0", 4, k_tot)
    p_up = ca.SX.sym("up", 2, k_tot)
    p_ref = ca.SX.sym("ref", 4, k_tot * n)
    f = 0
    g, lbg, ubg = [], [], []
    for k in range(k_tot):
        zprev = p_z0[:, k]
        uprev = p_up[:, k]
        for i in range(n):
            u = U[k][:, i]
            z = Z[k][:, i]
            g.append(z - f_model(zprev, u))
            lbg += [0.0] * 4
            ubg += [0.0] * 4
            if i >= 1:
                g.append(u - uprev)
                lbg += [-DA, -DD]
                ubg += [DA, DD]
            e = z - p_ref[:, k * n + i]
            f += sum(QZ[c] * e[c] ** 2 for c in range(4))
            f += sum(QU[c] * u[c] ** 2 + QDU[c] * (u[c] - uprev[c]) ** 2 for c in range(2))
            for (ox, oy) in CORNERS:
                g.append(z[1] + ox * ca.sin(z[2]) + oy * ca.cos(z[2]))
                lbg.append(Y_MIN)
                ubg.append(Y_MAX)
            zprev, uprev = z, u

    def corner(z, o, th):
        return z[0] * ca.cos(th) + z[1] * ca.sin(th) + o[0] * ca.cos(th - z[2]) + o[1] * ca.sin(th - z[2])

    for s, ((kind, a, b), i) in enumerate(terms):
        th, c = S[0, s], S[1, s]
        za = Z[a][:, i]
        for o in CORNERS:
            g.append(corner(za, o, th) - c)
            lbg.append(D_MIN / 2)
            ubg.append(ca.inf)
        if kind == "v":
            zb = Z[b][:, i]
            for o in CORNERS:
                g.append(corner(zb, o, th) - c)
                lbg.append(-ca.inf)
                ubg.append(-D_MIN / 2)
        else:
            for (qx, qy) in regions[b]:
                g.append(qx * ca.cos(th) + qy * ca.sin(th) - c)
                lbg.append(-ca.inf)
                ubg.append(-D_MIN / 2)
    x = ca.vertcat(*[ca.vec(U[k]) for k in range(k_tot)], *[ca.vec(Z[k]) for k in range(k_tot)], ca.vec(S))
    p = ca.vertcat(ca.vec(p_z0), ca.vec(p_up), ca.vec(p_ref))
    nlp = {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-5,
            "ipopt.mu_init": 1e-2, "ipopt.linear_solver": "mumps", "ipopt.max_iter": 100}
    solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
    return solver, terms, np.array(lbg, dtype=float), np.array(ubg, dtype=float)


def polygon(z):
    c, s = math.cos(z[2]), math.sin(z[2])
    return [(z[0] + c * ox - s * oy, z[1] + s * ox + c * oy) for (ox, oy) in CORNERS]


def sep_init(pa, pb):
    """Separating line between two convex polygons from their centroids' direction, placed
    between the support values (feasible when they are separable along that direction)."""
    ca_ = np.mean(pa, axis=0)
    cb = np.mean(pb, axis=0)
    d = ca_ - cb
    th = math.atan2(d[1], d[0])
    nvec = np.array([math.cos(th), math.sin(th)])
    amin = min(np.dot(nvec, q) for q in pa)
    bmax = max(np.dot(nvec, q) for q in pb)
    return th, 0.5 * (amin + bmax)


def closed_loop(name, k_tot, n, steps):
    z0, regions, target = scenario(name, k_tot)
    t0 = time.process_time()
    solver, terms, lbg, ubg = build(k_tot, n, regions)
    build_s = time.process_time() - t0
    nu, nz = 2 * n * k_tot, 4 * n * k_tot
    states = [[list(z)] for z in z0]
    inputs = [[] for _ in range(k_tot)]
    u_prev = [[0.0, 0.0] for _ in range(k_tot)]
    plan = [[[0.0, 0.0] for _ in range(n)] for _ in range(k_tot)]
    cpu, fails = [], 0
    for j in range(steps):
        zc = [states[k][-1] for k in range(k_tot)]
        warm_u = [[plan[k][min(i + 1, n - 1)] for i in range(n)] if j > 0 else plan[k] for k in range(k_tot)]
        traj = []
        for k in range(k_tot):
            z = zc[k]
            tr = []
            for i in range(n):
                z = f_num(z, warm_u[k][i])
                tr.append(z)
            traj.append(tr)
        x0 = []
        for k in range(k_tot):
            for i in range(n):
                x0 += warm_u[k][i]
        for k in range(k_tot):
            for i in range(n):
                x0 += traj[k][i]
        for ((kind, a, b), i) in terms:
            pa = polygon(traj[a][i])
            pb = polygon(traj[b][i]) if kind == "v" else regions[b]
            x0 += list(sep_init(pa, pb))
        lbx = np.full(len(x0), -np.inf)
        ubx = np.full(len(x0), np.inf)
        for k in range(k_tot):
            for i in range(n):
                o = (k * n + i) * 2
                lo = [-A_BOX, -D_BOX]
                hi = [A_BOX, D_BOX]
                if i == 0:
                    lo = [max(lo[0], u_prev[k][0] - DA), max(lo[1], u_prev[k][1] - DD)]
                    hi = [min(hi[0], u_prev[k][0] + DA), min(hi[1], u_prev[k][1] + DD)]
                lbx[o:o + 2], ubx[o:o + 2] = lo, hi
                zo = nu + (k * n + i) * 4
                lbx[zo + 3], ubx[zo + 3] = V_BOX
        refs = []
        for k in range(k_tot):
            for i in range(n):
                refs += reference(z0, target, k, (j + i + 1) * DT)
        p = np.concatenate([np.array(zc).reshape(-1), np.array(u_prev).reshape(-1), np.array(refs)])
        x0 = np.clip(np.array(x0), lbx, ubx)
        c0 = time.process_time()
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        cpu.append((time.process_time() - c0) * 1e3)
        ok = solver.stats()["success"]
        x = np.array(sol["x"]).reshape(-1)
        if ok:
            plan = [[[x[(k * n + i) * 2], x[(k * n + i) * 2 + 1]] for i in range(n)] for k in range(k_tot)]
            applied = [plan[k][0] for k in range(k_tot)]
        else:
            fails += 1
            plan = [[plan[k][min(i + 1, n - 1)] for i in range(n)] for k in range(k_tot)]
            applied = [plan[k][0] for k in range(k_tot)]
        for k in range(k_tot):
            a = min(max(applied[k][0], u_prev[k][0] - DA, -A_BOX), u_prev[k][0] + DA, A_BOX)
            d = min(max(applied[k][1], u_prev[k][1] - DD, -D_BOX), u_prev[k][1] + DD, D_BOX)
            inputs[k].append([a, d])
            states[k].append(f_num(states[k][-1], [a, d]))
            u_prev[k] = [a, d]
    return states, inputs, cpu, fails, build_s, z0, target


def closed_loop_cost(states, inputs, z0, target):
    j_cost = 0.0
    for k in range(len(states)):
        for j in range(1, len(states[k])):
            r = reference(z0, target, k, j * DT)
            j_cost += sum(QZ[c] * (states[k][j][c] - r[c]) ** 2 for c in range(4))
        up = [0.0, 0.0]
        for u in inputs[k]:
            j_cost += sum(QU[c] * u[c] ** 2 + QDU[c] * (u[c] - up[c]) ** 2 for c in range(2))
            up = u
    return j_cost


def read_rust(out_dir, k_tot):
    states = [[] for _ in range(k_tot)]
    inputs = [[] for _ in range(k_tot)]
    with open(os.path.join(out_dir, "trajectory.csv")) as fh:
        next(fh)
        for line in fh:
            f = line.strip().split(",")
            k = int(f[1])
            states[k].append([float(v) for v in f[2:6]])
            if f[6] not in ("", "nan"):
                inputs[k].append([float(f[6]), float(f[7])])
    with open(os.path.join(out_dir, "solver_log.json")) as fh:
        log = json.load(fh)
    with open(os.path.join(out_dir, "summary.json")) as fh:
        summary = json.load(fh)
    cpu = [s["solve_cpu_ms"] for s in log["steps"]]
    return states, inputs, cpu, summary


def pct(v):
    v = sorted(v)
    n = len(v)
    med = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
    return med, v[min(n, max(1, math.ceil(0.95 * n))) - 1], v[-1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rust-out", required=True, action="append",
                    help="output directory of `rsma-iov platoon simulate` (repeatable)")
    ap.add_argument("--scenario", default="s1")
    ap.add_argument("--vehicles", type=int, default=4)
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--json", help="append the result as one JSON line to this file")
    a = ap.parse_args()
    states, inputs, cpu, fails, build_s, z0, target = closed_loop(a.scenario, a.vehicles, a.horizon, a.steps)
    j_py = closed_loop_cost(states, inputs, z0, target)
    cm, cp, cx = pct(cpu)
    status = 0
    for out in a.rust_out:
        rs, ru, rcpu, summary = read_rust(out, a.vehicles)
        j_rust = closed_loop_cost(rs, ru, z0, target)
        ratios = [c / r for c, r in zip(cpu, rcpu) if r > 0]
        rm, rp, rx = pct(rcpu)
        res = {
            "scenario": a.scenario, "vehicles": a.vehicles, "horizon": a.horizon,
            "rust_backend": summary.get("backend"),
            "rust_cpu_ms": {"median": rm, "p95": rp, "max": rx},
            "casadi_ipopt_cpu_ms": {"median": cm, "p95": cp, "max": cx},
            "median_ratio_casadi_over_rust": cm / rm,
            "median_of_per_step_ratios": pct(ratios)[0],
            "closed_loop_cost_rust": j_rust,
            "closed_loop_cost_rust_summary": summary.get("closed_loop_cost"),
            "closed_loop_cost_casadi": j_py,
            "casadi_failed_steps": fails,
            "rust_failed_steps": summary.get("failed_steps"),
            "casadi_build_s": build_s,
            "casadi_version": ca.__version__,
        }
        print(json.dumps(res, indent=1))
        if a.json:
            with open(a.json, "a") as fh:
                fh.write(json.dumps(res) + "\n")
        if abs(j_rust - summary["closed_loop_cost"]) > 1e-6 * max(1.0, abs(j_rust)):
            print(f"error: {out}: the Rust summary's closed-loop cost disagrees with this script's formula",
                  file=sys.stderr)
            status = 1
    sys.exit(status)

if __name__ == "__main__":
    main()
