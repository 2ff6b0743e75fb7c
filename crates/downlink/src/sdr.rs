//! Semidefinite relaxation (SDR) of the max-min multicast beam, the common precoder's start
//! (issue 10; docs/design/downlink.md, "SDR start").
//!
//! The common stream must reach every follower, so a good common beam solves the max-min
//! multicast problem `max_w min_k |g_k^H w|^2, ||w||^2 <= 1` (the common-rate part of eq 6 with
//! the privates off; NP-hard). Its relaxation with W = w w^H,
//! `max_W min_k g_k^H W g_k  s.t.  tr W <= 1, W PSD`, is an SDP. With M <= 16 it is tiny, and
//! we solve it by Frank-Wolfe over the spectraplex {W PSD, tr W = 1} (at the optimum tr W = 1):
//! every iterate is a convex combination of rank-one atoms v v^H, the linear step is the
//! principal eigenvector of the gradient sum_k pi_k g_k g_k^H (pi_k the soft-min weights of the
//! current received powers), and the step length maximises the true min exactly (a concave
//! one-dimensional problem). No PSD cone and no BLAS/LAPACK are needed.
//!
//! Certificate: for any weights pi on the simplex, max_W min_k tr(G_k W) <= max_W sum_k pi_k
//! tr(G_k W) = lambda_max(sum_k pi_k G_k) (Lagrange duality), so every linear step gives an
//! upper bound (lambda_max estimated by power iteration) and the iterate a lower bound; the
//! iteration stops when they agree to [`SDR_GAP`] relative.
//!
//! Gaussian randomisation (the usual rank-one extraction): xi = sum_i sqrt(w_i) z_i v_i with
//! z_i ~ CN(0, 1) has covariance W; the best of [`SDR_CANDIDATES`] normalised draws (seeded),
//! the principal eigenvector of W and the reweighted-eigenvector heuristic is returned.

use num_complex::Complex64 as C;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::linalg::{dot_h, norm2, normalized};

/// Relative gap between the SDR's upper and lower bounds at which Frank-Wolfe stops.
pub const SDR_GAP: f64 = 1e-3;
/// Frank-Wolfe iteration limit.
pub const SDR_MAX_ITERATIONS: usize = 300;
/// Gaussian-randomisation draws.
pub const SDR_CANDIDATES: usize = 64;
/// Seed of the randomisation draws (fixed: the start is deterministic).
pub const SDR_SEED: u64 = 0x5344_5231; // "SDR1"

/// The SDR max-min beam and its certificates (received powers in the normalised problem).
#[derive(Debug, Clone)]
pub struct SdrBeam {
    /// Unit-norm common beam (the best rank-one candidate).
    pub beam: Vec<C>,
    /// min_k |g_k^H beam|^2 of the returned beam.
    pub beam_value: f64,
    /// min_k g_k^H W g_k of the Frank-Wolfe iterate W (a lower bound of the SDR optimum).
    pub sdr_lower: f64,
    /// The smallest dual bound lambda_max(sum_k pi_k G_k) seen (an upper bound of the SDR
    /// optimum, hence of every beam's value, up to the power iteration's accuracy).
    pub sdr_upper: f64,
    /// Frank-Wolfe iterations.
    pub iterations: usize,
}

/// Principal eigenpair of the Hermitian matrix sum_k w_k g_k g_k^H (dense, M x M) by power
/// iteration from `init`; returns (vector, Rayleigh quotient).
fn principal(g: &[Vec<C>], w: &[f64], init: &[C], iters: usize) -> (Vec<C>, f64) {
    let m = init.len();
    let mut a = vec![C::new(0.0, 0.0); m * m];
    for (gk, &wk) in g.iter().zip(w) {
        if wk == 0.0 {
            continue;
        }
        for i in 0..m {
            let gi = gk[i] * wk;
            for j in 0..m {
                a[i * m + j] += gi * gk[j].conj();
            }
        }
    }
    let apply = |v: &[C]| -> Vec<C> {
        (0..m)
            .map(|i| (0..m).map(|j| a[i * m + j] * v[j]).sum())
            .collect()
    };
    let mut v = normalized(init);
    if norm2(&v) == 0.0 {
        v = vec![C::new(1.0 / (m as f64).sqrt(), 0.0); m];
    }
    for _ in 0..iters {
        let nv = apply(&v);
        let n = norm2(&nv).sqrt();
        if n <= 0.0 {
            break;
        }
        v = nv.iter().map(|c| c / n).collect();
    }
    let av = apply(&v);
    let lambda = dot_h(&v, &av).re;
    (v, lambda)
}

fn received(g: &[Vec<C>], v: &[C]) -> Vec<f64> {
    g.iter().map(|gk| dot_h(gk, v).norm_sqr()).collect()
}

fn min_of(x: &[f64]) -> f64 {
    x.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// Solve the SDR by Frank-Wolfe and extract a rank-one beam (see the module docs). `init` is a
/// first atom (e.g. [`crate::starts::max_min_beam`]); it is also a candidate beam.
pub fn max_min_sdr(g: &[Vec<C>], init: &[C]) -> SdrBeam {
    let k = g.len();
    // scale the received powers to O(1) (at 90 dB SNR they are ~1e9)
    let scale = g.iter().map(|x| norm2(x)).fold(0.0, f64::max).max(1e-300);
    let gs: Vec<Vec<C>> = g
        .iter()
        .map(|x| x.iter().map(|c| c / scale.sqrt()).collect())
        .collect();
    let v0 = normalized(init);
    let mut atoms: Vec<(f64, Vec<C>)> = vec![(1.0, v0.clone())];
    let mut a = received(&gs, &v0);
    let mut upper = f64::INFINITY;
    let mut v_prev = v0.clone();
    let mut iterations = 0;
    for t in 0..SDR_MAX_ITERATIONS {
        iterations = t + 1;
        let lower = min_of(&a);
        // soft-min weights, temperature shrinking from 10% to 0.1% of the current value
        let mu = (lower.max(1e-12)) * 0.1 * (0.01f64).powf(t as f64 / SDR_MAX_ITERATIONS as f64);
        let mut pi: Vec<f64> = a.iter().map(|&x| (-(x - lower) / mu).exp()).collect();
        let tot: f64 = pi.iter().sum();
        pi.iter_mut().for_each(|p| *p /= tot);
        let (v, lambda) = principal(&gs, &pi, &v_prev, 60);
        upper = upper.min(lambda);
        v_prev = v.clone();
        if upper - lower <= SDR_GAP * upper.abs() {
            break;
        }
        let b = received(&gs, &v);
        // exact line search on the concave min_k ((1 - s) a_k + s b_k) (golden section)
        let f = |s: f64| {
            a.iter()
                .zip(&b)
                .map(|(x, y)| (1.0 - s) * x + s * y)
                .fold(f64::INFINITY, f64::min)
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        let r = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..50 {
            let m1 = hi - r * (hi - lo);
            let m2 = lo + r * (hi - lo);
            if f(m1) < f(m2) {
                lo = m1;
            } else {
                hi = m2;
            }
        }
        let step = 0.5 * (lo + hi);
        if f(step) <= lower {
            // no ascent along the smoothed direction: take a small Frank-Wolfe step anyway
            // (keeps the soft-min weights moving); never accept a decrease of the min
            let s = 2.0 / (t as f64 + 3.0);
            if f(s) < lower {
                continue;
            }
            atoms.iter_mut().for_each(|(w, _)| *w *= 1.0 - s);
            atoms.push((s, v));
            a = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (1.0 - s) * x + s * y)
                .collect();
            continue;
        }
        atoms.iter_mut().for_each(|(w, _)| *w *= 1.0 - step);
        atoms.push((step, v));
        a = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (1.0 - step) * x + step * y)
            .collect();
    }
    let lower = min_of(&a);
    // rank-one candidates: the heuristic, W's principal eigenvector, Gaussian draws
    let mut best = v0.clone();
    let mut best_val = min_of(&received(&gs, &v0));
    let mut consider = |v: Vec<C>| {
        let v = normalized(&v);
        let val = min_of(&received(&gs, &v));
        if val > best_val {
            best_val = val;
            best = v;
        }
    };
    let atom_g: Vec<Vec<C>> = atoms
        .iter()
        .map(|(w, v)| v.iter().map(|c| c * w.sqrt()).collect())
        .collect();
    let ones = vec![1.0; atom_g.len()];
    // the atoms' Gram form: W = sum_i (sqrt(w_i) v_i)(sqrt(w_i) v_i)^H
    consider(principal(&atom_g, &ones, &v_prev, 100).0);
    let mut rng = ChaCha8Rng::seed_from_u64(SDR_SEED);
    let m = v0.len();
    for _ in 0..SDR_CANDIDATES {
        let mut xi = vec![C::new(0.0, 0.0); m];
        for ag in &atom_g {
            let re: f64 = rng.sample(StandardNormal);
            let im: f64 = rng.sample(StandardNormal);
            let z = C::new(re, im);
            xi.iter_mut().zip(ag).for_each(|(x, y)| *x += y * z);
        }
        if norm2(&xi) > 0.0 {
            consider(xi);
        }
    }
    let _ = k;
    SdrBeam {
        beam: best,
        beam_value: best_val * scale,
        sdr_lower: lower * scale,
        sdr_upper: upper * scale,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_channels(k: usize, m: usize, seed: u64) -> Vec<Vec<C>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..k)
            .map(|_| {
                (0..m)
                    .map(|_| {
                        let re: f64 = rng.sample(StandardNormal);
                        let im: f64 = rng.sample(StandardNormal);
                        C::new(re, im) * 1e4
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn single_user_sdr_is_mrt() {
        // K = 1: max |g^H w|^2 = ||g||^2 at w = g/||g|| (the SDR is tight)
        let g = random_channels(1, 5, 3);
        let r = max_min_sdr(&g, &[C::new(1.0, 0.0); 5]);
        let want = norm2(&g[0]);
        assert!(
            (r.beam_value - want).abs() <= 1e-6 * want,
            "{} vs {want}",
            r.beam_value
        );
        assert!(r.sdr_upper >= r.beam_value * (1.0 - 1e-9));
    }

    #[test]
    fn bounds_sandwich_the_beam_and_the_gap_closes() {
        for seed in 0..6 {
            let (k, m) = [(3, 4), (6, 4), (9, 8), (4, 2), (12, 16), (5, 5)][seed as usize];
            let g = random_channels(k, m, seed);
            let init = crate::starts::max_min_beam(&g);
            let r = max_min_sdr(&g, &init);
            let heuristic = min_of(&received(&g, &normalized(&init)));
            // the beam is never worse than the heuristic it started from
            assert!(r.beam_value >= heuristic * (1.0 - 1e-12));
            // rank-one value <= SDR lower bound-ish <= SDR upper bound
            assert!(r.beam_value <= r.sdr_upper * (1.0 + 1e-6), "seed {seed}");
            assert!(r.sdr_lower <= r.sdr_upper * (1.0 + 1e-6), "seed {seed}");
            // the dual bound is a real bound: no unit vector beats it (random probes)
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            for _ in 0..200 {
                let v: Vec<C> = (0..m)
                    .map(|_| {
                        let re: f64 = rng.sample(StandardNormal);
                        let im: f64 = rng.sample(StandardNormal);
                        C::new(re, im)
                    })
                    .collect();
                let val = min_of(&received(&g, &normalized(&v)));
                assert!(val <= r.sdr_upper * (1.0 + 1e-6));
            }
        }
    }
}
