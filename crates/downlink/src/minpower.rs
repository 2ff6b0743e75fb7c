//! Unicast-only slots after the model is delivered (psi(t) = 0): the smallest transmit power
//! that meets every unicast demand R^th_k (19b with C_k = 0, no multicast).
//!
//! With the CSIT error treated as noise the SINR constraint
//! |h^H p_k|^2 >= gamma_k (sum_{i != k} |h^H p_i|^2 + s_k sum_i ||p_i||^2 + sigma^2)
//! is exactly a second-order cone after fixing the phase of h_k^H p_k (a classic result for
//! downlink beamforming), so no SCA is needed: one SOCP gives the global minimum power.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use num_complex::Complex64 as C;

use crate::error::DownlinkError;
use crate::problem::{Scheme, SlotProblem};
use crate::rates::{self, Precoders};

/// Result of [`solve_min_power`].
#[derive(Debug, Clone, PartialEq)]
pub struct MinPowerSolution {
    /// The demands are met within the power budget P_t.
    pub feasible: bool,
    /// Minimum total power (W) meeting the demands (may exceed the budget; then infeasible).
    /// Infinite when no power up to 100 x the budget meets them (e.g. interference-limited
    /// demands on parallel channels).
    pub power_w: f64,
    /// Private precoders (physical), None when no power meets the demands.
    pub precoders: Option<Precoders>,
    /// Private rates (bit/s) of the returned precoders, from scratch.
    pub private_bps: Vec<f64>,
    /// Wall-clock time.
    pub solve_seconds: f64,
}

/// Minimum power meeting the unicast demands (see the module docs). The scheme of `problem`
/// is ignored: after delivery every scheme sends private unicast streams only.
pub fn solve_min_power(problem: &SlotProblem) -> Result<MinPowerSolution, DownlinkError> {
    let t0 = Instant::now();
    let np = problem.normalize()?;
    let k = np.k();
    let m = np.m;
    let gamma: Vec<f64> = np.rth.iter().map(|r| 2f64.powf(*r) - 1.0).collect();
    let gn: Vec<f64> =
        np.g.iter()
            .map(|g| crate::linalg::norm2(g).sqrt())
            .collect();
    // variable scale: power needed without interference
    let kappa = (0..k)
        .map(|u| gamma[u] / (gn[u] * gn[u]))
        .sum::<f64>()
        .sqrt();
    if kappa == 0.0 {
        return Ok(MinPowerSolution {
            feasible: true,
            power_w: 0.0,
            precoders: Some(Precoders {
                common: None,
                private: vec![vec![C::new(0.0, 0.0); m]; k],
            }),
            private_bps: vec![0.0; k],
            solve_seconds: t0.elapsed().as_secs_f64(),
        });
    }
    // variables: tau, then x_k (2M reals each)
    let n = 1 + 2 * m * k;
    let xr = |u: usize, a: usize| 1 + 2 * (u * m + a);
    let xi = |u: usize, a: usize| 2 + 2 * (u * m + a);
    let (mut ii, mut jj, mut vv, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut cones = Vec::new();
    let push = |ii: &mut Vec<usize>,
                jj: &mut Vec<usize>,
                vv: &mut Vec<f64>,
                r: usize,
                c: usize,
                v: f64| {
        ii.push(r);
        jj.push(c);
        vv.push(v);
    };
    // zero cone: Im(g_u^H x_u) = 0 for active users
    let active: Vec<usize> = (0..k).filter(|&u| gamma[u] > 0.0).collect();
    for &u in &active {
        let r = b.len();
        b.push(0.0);
        let g = &np.g[u];
        for a in 0..m {
            let gh = g[a] / gn[u];
            // Im(conj(g) x) = gr xi - gi xr
            push(&mut ii, &mut jj, &mut vv, r, xi(u, a), gh.re);
            push(&mut ii, &mut jj, &mut vv, r, xr(u, a), -gh.im);
        }
    }
    if !active.is_empty() {
        cones.push(SupportedConeT::ZeroConeT(active.len()));
    }
    // objective cone: ||x|| <= tau
    let r0 = b.len();
    b.push(0.0);
    push(&mut ii, &mut jj, &mut vv, r0, 0, -1.0);
    for u in 0..k {
        for a in 0..m {
            let r = b.len();
            b.push(0.0);
            push(&mut ii, &mut jj, &mut vv, r, xr(u, a), -1.0);
            let r = b.len();
            b.push(0.0);
            push(&mut ii, &mut jj, &mut vv, r, xi(u, a), -1.0);
        }
    }
    cones.push(SupportedConeT::SecondOrderConeT(1 + 2 * m * k));
    // keep the problem bounded: at most 100 x the budget (interference-limited demands make
    // the unbounded problem infeasible at any power, which an IPM certifies poorly)
    let rb = b.len();
    b.push(10.0 / kappa);
    push(&mut ii, &mut jj, &mut vv, rb, 0, 1.0);
    cones.push(SupportedConeT::NonnegativeConeT(1));
    // SINR cones
    for &u in &active {
        let g = &np.g[u];
        let s = np.err_var[u];
        let lead = (1.0 + 1.0 / gamma[u]).sqrt();
        let r = b.len();
        b.push(0.0);
        for a in 0..m {
            let gh = g[a] / gn[u];
            // Re(conj(g) x) = gr xr + gi xi
            push(&mut ii, &mut jj, &mut vv, r, xr(u, a), -lead * gh.re);
            push(&mut ii, &mut jj, &mut vv, r, xi(u, a), -lead * gh.im);
        }
        for i in 0..k {
            let rre = b.len();
            b.push(0.0);
            let rim = b.len();
            b.push(0.0);
            for a in 0..m {
                let gh = g[a] / gn[u];
                push(&mut ii, &mut jj, &mut vv, rre, xr(i, a), -gh.re);
                push(&mut ii, &mut jj, &mut vv, rre, xi(i, a), -gh.im);
                push(&mut ii, &mut jj, &mut vv, rim, xi(i, a), -gh.re);
                push(&mut ii, &mut jj, &mut vv, rim, xr(i, a), gh.im);
            }
        }
        let mut dim = 1 + 2 * k;
        if s > 0.0 {
            let c = s.sqrt() / gn[u];
            for i in 0..k {
                for a in 0..m {
                    let r = b.len();
                    b.push(0.0);
                    push(&mut ii, &mut jj, &mut vv, r, xr(i, a), -c);
                    let r = b.len();
                    b.push(0.0);
                    push(&mut ii, &mut jj, &mut vv, r, xi(i, a), -c);
                }
            }
            dim += 2 * m * k;
        }
        b.push(1.0 / (gn[u] * kappa)); // the noise term, constant
        dim += 1;
        cones.push(SupportedConeT::SecondOrderConeT(dim));
    }
    let a = CscMatrix::new_from_triplets(b.len(), n, ii, jj, vv);
    let p = CscMatrix::<f64>::zeros((n, n));
    let mut q = vec![0.0; n];
    q[0] = 1.0;
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("static Clarabel settings are valid");
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| DownlinkError::Solver(e.to_string()))?;
    solver.solve();
    let status = solver.solution.status;
    if matches!(
        status,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    ) {
        return Ok(MinPowerSolution {
            feasible: false,
            power_w: f64::INFINITY,
            precoders: None,
            private_bps: Vec::new(),
            solve_seconds: t0.elapsed().as_secs_f64(),
        });
    }
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(DownlinkError::Solver(format!(
            "min-power SOCP ended with status {status:?}"
        )));
    }
    let x = &solver.solution.x;
    let sqrt_p = problem.power_w().sqrt();
    let private: Vec<Vec<C>> = (0..k)
        .map(|u| {
            (0..m)
                .map(|a| C::new(x[xr(u, a)], x[xi(u, a)]) * (kappa * sqrt_p))
                .collect()
        })
        .collect();
    let pre = Precoders {
        common: None,
        private,
    };
    let power_w = pre.power_w();
    // from-scratch check with a zero common precoder (MU-LP rates = private rates)
    let check = SlotProblem {
        scheme: Scheme::Mulp,
        ..problem.clone()
    };
    let eval = rates::evaluate(
        &check,
        &Precoders {
            common: Some(vec![C::new(0.0, 0.0); m]),
            private: pre.private.clone(),
        },
    )?;
    let meets = eval
        .private_bps
        .iter()
        .zip(&problem.unicast_min_bps)
        .all(|(r, d)| *r >= d * (1.0 - 1e-6));
    Ok(MinPowerSolution {
        feasible: meets && power_w <= problem.power_w() * (1.0 + 1e-9),
        power_w,
        precoders: Some(pre),
        private_bps: eval.private_bps,
        solve_seconds: t0.elapsed().as_secs_f64(),
    })
}
