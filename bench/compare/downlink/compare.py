#!/usr/bin/env python3
"""Side-by-side comparison: the Rust SCA (rsma-downlink on Clarabel.rs) against the same SCA
written in CVXPY (DPP-parameterised, solved by Clarabel through CVXPY), on the same cases,
from the same deterministic starts, with the same stopping rule, in one run.

    bench/compare/.venv/bin/python bench/compare/downlink/compare.py

(set-up once: python3 -m venv bench/compare/.venv && bench/compare/.venv/bin/pip install cvxpy clarabel numpy)

The Rust side (examples/compare_cases.rs) writes the normalised cases, the starts and its own
median times; this script re-solves every case with CVXPY and prints time ratios and the
relative C0 difference. Formulation and scaling mirror crates/downlink/src/sca.rs.
"""
import json
import math
import os
import subprocess
import sys
import time

import cvxpy as cp
import numpy as np

LN2 = math.log(2.0)
AMP_FLOOR = 1e-4
BIG = 1e3
ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def noma_order(g):
    return sorted(range(len(g)), key=lambda k: (float(np.vdot(g[k], g[k]).real), k))


def structure(scheme, g):
    k = len(g)
    links = []  # (stream, user, interferers, error_streams, demand_of)
    if scheme in ("rsma", "mulp"):
        priv = list(range(1, k + 1))
        for u in range(k):
            links.append((0, u, priv, list(range(0, k + 1)), u, (k + u, 1 + u)))
        for u in range(k):
            links.append((1 + u, u, [i for i in priv if i != 1 + u], priv, u, None))
        return k + 1, links
    order = noma_order(g)
    for i in range(k):
        for j in range(i, k):
            links.append((order[i], order[j], order[i + 1:], order[i:], order[i], None))
    return k, links


def link_value(g, s_err, link, q):
    s, u, inter, errs = link[:4]
    sig = np.vdot(g[u], q[s])
    xi = sum(abs(np.vdot(g[u], q[i])) ** 2 for i in inter) + s_err[u] * sum(np.vdot(q[i], q[i]).real for i in errs) + 1.0
    return sig, xi, abs(sig) ** 2 / xi


def point_objective(scheme, g, s_err, rth, links, q, margin):
    k = len(g)
    rates = [math.log2(1.0 + link_value(g, s_err, l, q)[2]) for l in links]
    if scheme == "rsma":
        rc = min(rates[:k])
        c0 = rc - sum(max(0.0, rth[u] + margin - rates[k + u]) for u in range(k))
        return c0, c0 >= 0.0
    if scheme == "mulp":
        return min(rates[:k]), all(rates[k + u] >= rth[u] + margin for u in range(k))
    c0 = min(r - rth[l[4]] - margin for l, r in zip(links, rates))
    return c0, c0 >= 0.0


class Subproblem:
    """Eq 30 for one scheme/phase as a DPP-parameterised CVXPY problem (compiled once)."""

    def __init__(self, scheme, k, m, n_streams, links, phase2, rth, margin):
        self.links = links
        self.m = m
        self.obj = cp.Variable()
        self.C = cp.Variable(k) if scheme == "rsma" else None
        self.x = [cp.Variable(2 * m) for _ in range(n_streams)]
        self.pi = cp.Variable(n_streams)
        nl = len(links)
        self.alpha = cp.Variable(nl)
        self.theta = cp.Variable(nl)
        self.y = cp.Variable(nl)
        self.amp = cp.Parameter(n_streams, nonneg=True)
        self.amp2 = cp.Parameter(n_streams, nonneg=True)
        # error coefficient e_l * a_i^2 of each error stream (pi is in units of a_i^2, as in sca.rs)
        self.ea = [cp.Parameter(len(l[3]), nonneg=True) for l in links]
        self.p1 = [cp.Parameter(2 * m) for _ in links]
        self.p2 = cp.Parameter(nl)
        self.p3 = cp.Parameter(nl)
        self.d = cp.Parameter(nl)
        self.L = cp.Parameter(nl)
        self.ratio = cp.Parameter(nl)  # xi_p^n / xi_c^n of chained common links
        self.cre = [[cp.Parameter(2 * m) for _ in (l[2] if l[5] is None else [0])] for l in links]
        self.cim = [[cp.Parameter(2 * m) for _ in (l[2] if l[5] is None else [0])] for l in links]
        cons = []
        if phase2 and scheme != "noma":
            cons.append(self.obj >= 0)
        if self.C is not None:
            cons.append(self.C >= 0)
        cons.append(self.amp2 @ self.pi <= 1)
        for s in range(n_streams):
            cons.append(cp.sum_squares(self.x[s]) <= self.pi[s])
        self.cone_inter = []
        for li, (s, u, inter, errs, dem, chain) in enumerate(links):
            cons.append(self.theta[li] - self.p3[li] <= self.p1[li] @ self.x[s] - self.p2[li] * self.y[li])
            if chain is not None:
                # xi^c >= xi^p + |g^H q_u|^2 + s ||q_c||^2 (as in sca.rs)
                inter = [chain[1]]
                lhs = self.y[li] - self.ratio[li] * self.y[chain[0]] - self.ea[li][0] * self.pi[errs[0]]
            else:
                lhs = self.y[li] - self.d[li] - self.ea[li] @ cp.hstack([self.pi[i] for i in errs])
            self.cone_inter.append(inter)
            if inter:
                terms = []
                for n_i, i in enumerate(inter):
                    terms.append(self.cre[li][n_i] @ self.x[i])
                    terms.append(self.cim[li][n_i] @ self.x[i])
                cons.append(cp.sum_squares(cp.hstack(terms)) <= lhs)
            else:
                cons.append(lhs >= 0)
            cons.append(cp.exp(LN2 * (self.alpha[li] - self.L[li])) <= self.theta[li])
        mg = margin if phase2 else 0.0
        if scheme in ("rsma", "mulp"):
            split = cp.sum(self.C) if self.C is not None else 0.0
            for u in range(k):
                cons.append((self.obj if phase2 else 0.0) + split <= self.alpha[u])
            for u in range(k):
                c_u = self.C[u] if self.C is not None else 0.0
                cons.append(c_u + self.alpha[k + u] >= rth[u] + mg + (0.0 if phase2 else self.obj))
        else:
            for li, l in enumerate(links):
                cons.append(self.alpha[li] >= rth[l[4]] + margin + self.obj)
        cons.append(self.obj <= BIG)
        self.problem = cp.Problem(cp.Maximize(self.obj), cons)
        assert self.problem.is_dcp(dpp=True)

    def set_point(self, g, s_err, q):
        m = self.m
        amp = np.array([max(np.linalg.norm(v), AMP_FLOOR) for v in q])
        self.amp.value = amp
        self.amp2.value = amp ** 2
        p2 = np.zeros(len(self.links)); p3 = np.zeros(len(self.links))
        d = np.zeros(len(self.links)); e = np.zeros(len(self.links)); L = np.zeros(len(self.links))
        ratio = np.zeros(len(self.links))
        xis = [link_value(g, s_err, l, q)[1] for l in self.links]
        for li, link in enumerate(self.links):
            s, u, inter, errs, _, chain = link
            sig, xi, sinr = link_value(g, s_err, link, q)
            if chain is not None:
                ratio[li] = xis[chain[0]] / xi
                inter = [chain[1]]
            v = 1.0 + sinr
            u2 = abs(sig) ** 2
            coef = sinr / v
            if u2 > 0 and sinr > 1e-14:
                w = g[u] * sig * (amp[s] / u2)
            else:
                w = np.zeros(m, dtype=complex)
            p1 = np.empty(2 * m)
            p1[0::2] = 2 * coef * w.real
            p1[1::2] = 2 * coef * w.imag
            self.p1[li].value = p1
            p2[li] = coef; p3[li] = 1.0 / v; d[li] = 0.0 if chain is not None else 1.0 / xi; e[li] = s_err[u] / xi; L[li] = math.log2(v)
            self.ea[li].value = np.array([e[li] * amp[i] ** 2 for i in errs])
            for n_i, i in enumerate(inter):
                c = amp[i] / math.sqrt(xi)  # Rust carries 2c in its rotated cone
                cre = np.empty(2 * m); cim = np.empty(2 * m)
                cre[0::2] = c * g[u].real; cre[1::2] = c * g[u].imag
                cim[0::2] = -c * g[u].imag; cim[1::2] = c * g[u].real
                self.cre[li][n_i].value = cre
                self.cim[li][n_i].value = cim
        self.ratio.value = ratio
        self.p2.value = p2; self.p3.value = p3; self.d.value = d; self.L.value = L
        return amp

    OPTIONS = {}

    def solve(self):
        try:
            self.problem.solve(solver=cp.CLARABEL, **Subproblem.OPTIONS)
        except cp.error.SolverError:
            return False
        return self.problem.status in ("optimal", "optimal_inaccurate")

    def point(self, amp):
        return [amp[s] * (x.value[0::2] + 1j * x.value[1::2]) for s, x in enumerate(self.x)]


def run_sca(scheme, g, s_err, rth, start, sub, settings):
    """Algorithm 2 with the feasibility phase, mirroring sca::run."""
    _, links = structure(scheme, g)
    margin = settings["demand_margin"]; tol = settings["tolerance"]
    # as sca::run: drop the components outside range(H) (they only cost power)
    h = np.column_stack(g)
    proj = h @ np.linalg.pinv(h)
    q = [proj @ np.array(v) for v in start]
    tot = sum(np.vdot(v, v).real for v in q)
    if tot > 1:
        q = [v / math.sqrt(tot) for v in q]
    c0, feas = point_objective(scheme, g, s_err, rth, links, q, margin)
    phase2 = feas or scheme == "noma"
    value = c0 if phase2 else -math.inf
    its = 0
    beta = 1.0
    failed = False
    for it in range(settings["max_sca_iterations"]):
        sp = sub[phase2]
        amp = sp.set_point(g, s_err, q)
        ok = sp.solve()
        its += 1
        if not ok:
            failed = it == 0 or not phase2
            break
        qn = sp.point(amp)
        tot = sum(np.vdot(v, v).real for v in qn)
        if tot > 1:
            qn = [v / math.sqrt(tot) for v in qn]
        c0n, feasn = point_objective(scheme, g, s_err, rth, links, qn, margin)
        if not phase2:
            slack = float(sp.obj.value)
            prev = value
            q = qn
            if feasn:
                phase2 = True
                value = c0n
            else:
                value = slack
                if abs(slack - prev) <= tol * max(abs(slack), 1.0):
                    break
        else:
            if (scheme != "noma" and not feasn) or c0n < value - 1e-9 * max(abs(value), 1.0):
                break
            done = abs(c0n - value) <= tol * max(abs(c0n), 1.0)
            prev_q = q
            q = qn; value = c0n
            if not done and settings["extrapolation"]:
                # as sca.rs: q + beta (q - prev), kept only if it meets the demands and helps
                qe = [a + beta * (a - b) for a, b in zip(q, prev_q)]
                tot = sum(np.vdot(v, v).real for v in qe)
                if tot > 1:
                    qe = [v / math.sqrt(tot) for v in qe]
                c0e, feas_e = point_objective(scheme, g, s_err, rth, links, qe, margin)
                if (scheme == "noma" or feas_e) and c0e > value:
                    q = qe; value = c0e
                    beta = min(2.0 * beta, 8.0)
                else:
                    beta = 1.0
            if done:
                break
    c0, feas = point_objective(scheme, g, s_err, rth, links, q, 0.0)
    feas = feas and phase2 and not failed
    return (c0 if feas else -math.inf), feas, q, its


def solve_case(case, settings, subs_cache):
    scheme = case["scheme"]
    g = [np.array([complex(a, b) for a, b in row]) for row in case["g"]]
    s_err = case["err_var"]; rth = case["rth"]
    k, m = len(g), len(g[0])
    starts = [[np.array([complex(a, b) for a, b in v]) for v in st] for st in case["starts"]]

    def subs(sch):
        # with a cache, the second solve of a case re-uses the compiled (DPP) problems
        if subs_cache is not None and sch in subs_cache:
            return subs_cache[sch]
        n_streams, links = structure(sch, g)
        made = {ph: Subproblem(sch, k, m, n_streams, links, ph, rth, settings["demand_margin"]) for ph in (False, True)}
        if subs_cache is not None:
            subs_cache[sch] = made
        return made

    t0 = time.perf_counter()
    c0_cpu = time.process_time()
    cand = list(starts)
    iters = 0
    if scheme == "rsma" and settings["rs_from_mulp"]:
        sub_m = subs("mulp")
        best = None
        mulp_starts = [[np.array([complex(a, b) for a, b in v]) for v in st] for st in case["mulp_starts"]]
        for st in mulp_starts:
            c0, feas, q, its = run_sca("mulp", g, s_err, rth, st, sub_m, settings)
            iters += its
            if feas and (best is None or c0 > best[0]):
                best = (c0, q)
        if best is not None:
            # as slot.rs: the MU-LP optimum counts as one of RS's starts
            cand = [best[1]] + starts[:max(0, len(starts) - 1)]
    sub = subs(scheme)
    best = -math.inf
    feas_any = False
    for st in cand:
        c0, feas, _, its = run_sca(scheme, g, s_err, rth, st, sub, settings)
        iters += its
        if feas:
            feas_any = True
            best = max(best, c0)
    return feas_any, best, time.perf_counter() - t0, iters, time.process_time() - c0_cpu


def main():
    reps = os.environ.get("RUST_REPS", "20")
    cmd = ["cargo", "run", "--release", "-q", "-p", "rsma-downlink", "--example", "compare_cases", "--", reps]
    print("running:", " ".join(cmd), file=sys.stderr)
    data = json.loads(subprocess.check_output(cmd, cwd=ROOT))
    settings = data["settings"]
    # the same Clarabel settings as the Rust side
    t = settings["conic_tolerance"]
    Subproblem.OPTIONS = dict(tol_gap_abs=t, tol_gap_rel=t, tol_feas=t, max_iter=settings["conic_max_iter"],
                              iterative_refinement_max_iter=settings["conic_refinement_max_iter"],
                              iterative_refinement_reltol=settings["conic_refinement_reltol"])
    print(f"{'case':<18} {'rust ms':>9} {'cvxpy ms':>10} {'ratio':>7} {'rust cpu':>9} {'py cpu':>9} {'cpu ratio':>9} {'it rs':>6} {'it py':>6} {'C0 rust':>10} {'C0 cvxpy':>10} {'rel diff':>9}"
          f" {'py warm':>8} {'w ratio':>7} {'rs pool':>8} {'p ratio':>7}")
    ratios = []; diffs = []; cpu_ratios = []; same_it = []; warm_ratios = []; pool_ratios = []
    for case in data["cases"]:
        feas, c0, secs, its, cpu = solve_case(case, settings, None)
        # warm: the same case again on the problems compiled by a first solve
        cache = {}
        solve_case(case, settings, cache)
        _, _, warm, _, _ = solve_case(case, settings, cache)
        r = case["rust"]
        ratio = secs / r["median_seconds"]
        ratios.append(ratio)
        warm_ratios.append(warm / r["median_seconds"])
        pool_ratios.append(secs / r["median_seconds_pool"])
        if abs(r["sca_iterations_total"] - its) <= 2:
            same_it.append(ratio)
        rcpu = r.get("cpu_seconds")
        cpu_ratio = cpu / rcpu if rcpu else float("nan")
        if rcpu:
            cpu_ratios.append(cpu_ratio)
        if feas and r["feasible"]:
            diff = (r["c0"] - c0) / abs(c0)
            diffs.append(diff)
            dtxt = f"{diff:+.2e}"
        else:
            dtxt = f"feas {r['feasible']}/{feas}"
        print(f"{case['name']:<18} {r['median_seconds']*1e3:9.2f} {secs*1e3:10.1f} {ratio:7.1f} {(rcpu or float('nan'))*1e3:9.2f} {cpu*1e3:9.1f} {cpu_ratio:9.1f} {r['sca_iterations_total']:6d} {its:6d} "
              f"{r['c0'] if r['feasible'] else float('nan'):10.5f} {c0 if feas else float('nan'):10.5f} {dtxt:>9}"
              f" {warm*1e3:8.1f} {warm_ratios[-1]:7.1f} {r['median_seconds_pool']*1e3:8.2f} {pool_ratios[-1]:7.1f}")
    gm = math.exp(sum(math.log(x) for x in ratios) / len(ratios))
    print(f"geometric-mean speed-up of Rust over CVXPY: {gm:.1f}x (min {min(ratios):.1f}x, max {max(ratios):.1f}x)")
    if same_it:
        gs = math.exp(sum(math.log(x) for x in same_it) / len(same_it))
        print(f"geometric-mean speed-up over the {len(same_it)} cases where both took the same SCA iterations (+-2): {gs:.1f}x")
    if cpu_ratios:
        gc = math.exp(sum(math.log(x) for x in cpu_ratios) / len(cpu_ratios))
        print(f"geometric-mean CPU-time speed-up: {gc:.1f}x (min {min(cpu_ratios):.1f}x, max {max(cpu_ratios):.1f}x)"
              " - insensitive to other jobs on a shared machine")
    gw = math.exp(sum(math.log(x) for x in warm_ratios) / len(warm_ratios))
    print(f"geometric-mean speed-up over CVXPY re-solving on problems it had compiled (no DPP compilation): {gw:.1f}x"
          f" (min {min(warm_ratios):.1f}x, max {max(warm_ratios):.1f}x)")
    gp = math.exp(sum(math.log(x) for x in pool_ratios) / len(pool_ratios))
    threads = data["cases"][0]["rust"]["pool_threads"]
    print(f"geometric-mean wall-clock speed-up with Rust's starts on its rayon pool ({threads} threads, as `rsma-iov downlink solve`"
          f" runs them) over sequential CVXPY with compilation: {gp:.1f}x (min {min(pool_ratios):.1f}x, max {max(pool_ratios):.1f}x)")
    if diffs:
        print(f"C0 (Rust - CVXPY)/CVXPY: min {min(diffs):+.2e}, max {max(diffs):+.2e}")
    print("note: the first CVXPY column includes one DPP compilation per scheme/phase per case (the first solve);"
          " 'py warm' re-solves on the compiled problems. Rust times are medians of repeated whole solves"
          " (starts sequential on 1 thread; 'rs pool' on rayon's pool).")


if __name__ == "__main__":
    main()
