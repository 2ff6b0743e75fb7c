//! Coordinates of the precoders inside the SCA subproblem (docs/model/downlink.md, "Range-space
//! coordinates").
//!
//! Every rate of eqs 6-10 (with the eq-11 error terms) depends on a precoder q only through the
//! signals g_u^H q and its power ||q||^2. The component of q outside range(H), H = [g_1 .. g_K],
//! changes no signal and only adds power (and CSIT-error noise), so an optimum lies in range(H)
//! and the subproblem can work there without loss: q_s = T x_s with x_s in C^r, r = rank(H).
//!
//! Two bases are used:
//! * **channel coordinates** (H of full column rank, not nearly singular): T = Hn (Hn^H Hn)^-1
//!   with Hn the unit-norm channels, so x_{s,u} = g_u^H q_s / ||g_u||. Every signal is then one
//!   coordinate (the interference rows of eq 25b/26d have one nonzero instead of 2M) and the
//!   power is ||L^-1 x||^2 with Hn^H Hn = L L^H;
//! * **orthonormal** (anything else, e.g. the `paper` model's parallel channels, r = 1, or
//!   K > M): T = Q from Gram-Schmidt of the channels, ||q|| = ||x||.

use num_complex::Complex64 as C;

use crate::linalg::{dot_h, norm2};

/// Smallest Cholesky pivot (squared, of the unit-diagonal Gram matrix) for which channel
/// coordinates are used; below it the channels are close to linearly dependent and the
/// orthonormal basis is better conditioned.
const MIN_PIVOT: f64 = 1e-4;
/// Relative residual below which Gram-Schmidt treats a channel as dependent.
const RANK_TOL: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BasisKind {
    Channel,
    Orthonormal,
}

/// q = T x for every stream; see the module doc.
#[derive(Debug, Clone)]
pub(crate) struct Basis {
    pub kind: BasisKind,
    /// Dimension r of the coordinates.
    pub r: usize,
    /// Columns of T (r of them, length M).
    t: Vec<Vec<C>>,
    /// Rows of the left inverse: x = P q for q in range(H) (r rows of length M).
    left: Vec<Vec<C>>,
    /// g_u^H q = ghat_u^H x with ghat_u = T^H g_u (length r).
    ghat: Vec<Vec<C>>,
    /// Row-major r x r lower-triangular R with ||T x|| = ||R x|| (channel coordinates).
    metric: Vec<C>,
}

impl Basis {
    pub fn new(g: &[Vec<C>]) -> Self {
        Self::channel(g).unwrap_or_else(|| Self::orthonormal(g))
    }

    fn channel(g: &[Vec<C>]) -> Option<Self> {
        let k = g.len();
        let m = g.first()?.len();
        if k > m {
            return None;
        }
        let norms: Vec<f64> = g.iter().map(|v| norm2(v).sqrt()).collect();
        if norms.iter().any(|&n| !(n > 0.0 && n.is_finite())) {
            return None;
        }
        let hn: Vec<Vec<C>> = g
            .iter()
            .zip(&norms)
            .map(|(v, &n)| v.iter().map(|c| c / n).collect())
            .collect();
        // Gram G = Hn^H Hn = L L^H (Cholesky, row-major lower L)
        let mut l = vec![C::new(0.0, 0.0); k * k];
        for i in 0..k {
            for j in 0..=i {
                // G_ij = hn_i^H hn_j = sum_p L_ip conj(L_jp)
                let mut acc = dot_h(&hn[i], &hn[j]);
                for p in 0..j {
                    acc -= l[i * k + p] * l[j * k + p].conj();
                }
                if i == j {
                    let d = acc.re;
                    if d < MIN_PIVOT {
                        return None;
                    }
                    l[i * k + i] = C::new(d.sqrt(), 0.0);
                } else {
                    l[i * k + j] = acc / l[j * k + j].re;
                }
            }
        }
        // R = L^-1 (lower triangular), by forward substitution on the identity
        let mut rinv = vec![C::new(0.0, 0.0); k * k];
        for col in 0..k {
            for i in col..k {
                let mut acc = if i == col {
                    C::new(1.0, 0.0)
                } else {
                    C::new(0.0, 0.0)
                };
                for p in col..i {
                    acc -= l[i * k + p] * rinv[p * k + col];
                }
                rinv[i * k + col] = acc / l[i * k + i].re;
            }
        }
        // G^-1 = R^H R; T = Hn G^-1: column j = sum_u hn_u (G^-1)_{u j}
        let mut ginv = vec![C::new(0.0, 0.0); k * k];
        for u in 0..k {
            for j in 0..k {
                ginv[u * k + j] = (0..k)
                    .map(|p| rinv[p * k + u].conj() * rinv[p * k + j])
                    .sum();
            }
        }
        let t: Vec<Vec<C>> = (0..k)
            .map(|j| {
                (0..m)
                    .map(|a| (0..k).map(|u| hn[u][a] * ginv[u * k + j]).sum())
                    .collect()
            })
            .collect();
        let ghat = (0..k)
            .map(|u| {
                let mut e = vec![C::new(0.0, 0.0); k];
                e[u] = C::new(norms[u], 0.0);
                e
            })
            .collect();
        Some(Basis {
            kind: BasisKind::Channel,
            r: k,
            t,
            left: hn,
            ghat,
            metric: rinv,
        })
    }

    fn orthonormal(g: &[Vec<C>]) -> Self {
        let m = g.first().map_or(0, |v| v.len());
        let mut q: Vec<Vec<C>> = Vec::new();
        for v in g {
            let n0 = norm2(v).sqrt();
            if !(n0 > 0.0 && n0.is_finite()) {
                continue;
            }
            let mut w: Vec<C> = v.iter().map(|c| c / n0).collect();
            for _ in 0..2 {
                // twice is enough (Kahan-Parlett)
                for b in &q {
                    let c = dot_h(b, &w);
                    w.iter_mut().zip(b).for_each(|(x, y)| *x -= y * c);
                }
            }
            let n = norm2(&w).sqrt();
            if n > RANK_TOL.sqrt() && q.len() < m {
                q.push(w.iter().map(|c| c / n).collect());
            }
        }
        if q.is_empty() {
            // all channels zero: any unit vector (every rate is zero anyway)
            let mut e = vec![C::new(0.0, 0.0); m.max(1)];
            e[0] = C::new(1.0, 0.0);
            q.push(e);
        }
        let r = q.len();
        let ghat = g
            .iter()
            .map(|gu| q.iter().map(|b| dot_h(b, gu)).collect())
            .collect();
        let mut metric = vec![C::new(0.0, 0.0); r * r];
        (0..r).for_each(|i| metric[i * r + i] = C::new(1.0, 0.0));
        Basis {
            kind: BasisKind::Orthonormal,
            r,
            t: q.clone(),
            left: q,
            ghat,
            metric,
        }
    }

    /// Nonzero pattern of ghat_u: (coordinate, ghat_{u,a}). Fixed by the kind and r, so the
    /// conic matrix keeps its sparsity pattern whatever the channel values.
    pub fn ghat_entries(&self, u: usize) -> Vec<(usize, C)> {
        match self.kind {
            BasisKind::Channel => vec![(u, self.ghat[u][u])],
            BasisKind::Orthonormal => self.ghat[u].iter().cloned().enumerate().collect(),
        }
    }

    /// Nonzero pattern of row j of R: (coordinate, R_{j,a}).
    pub fn metric_row(&self, j: usize) -> Vec<(usize, C)> {
        match self.kind {
            BasisKind::Channel => (0..=j).map(|a| (a, self.metric[j * self.r + a])).collect(),
            BasisKind::Orthonormal => vec![(j, C::new(1.0, 0.0))],
        }
    }

    /// q = T x.
    pub fn to_precoder(&self, x: &[C]) -> Vec<C> {
        let m = self.t[0].len();
        let mut q = vec![C::new(0.0, 0.0); m];
        for (col, &xa) in self.t.iter().zip(x) {
            q.iter_mut().zip(col).for_each(|(o, c)| *o += c * xa);
        }
        q
    }

    /// x = P q (for q in range(H); otherwise the coordinates of its projection).
    pub fn to_coords(&self, q: &[C]) -> Vec<C> {
        self.left.iter().map(|row| dot_h(row, q)).collect()
    }

    /// Orthogonal projection of q onto range(H) (= T P q).
    pub fn project(&self, q: &[C]) -> Vec<C> {
        self.to_precoder(&self.to_coords(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(k: usize, m: usize, seed: u64) -> Vec<Vec<C>> {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        (0..k)
            .map(|_| {
                (0..m)
                    .map(|_| C::new(r.gen::<f64>() - 0.5, r.gen::<f64>() - 0.5) * 3e4)
                    .collect()
            })
            .collect()
    }

    fn check(g: &[Vec<C>], expect: BasisKind, seed: u64) {
        let b = Basis::new(g);
        assert_eq!(b.kind, expect);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x: Vec<C> = (0..b.r)
            .map(|_| C::new(rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5))
            .collect();
        let q = b.to_precoder(&x);
        // signals two ways
        for (u, gu) in g.iter().enumerate() {
            let direct = dot_h(gu, &q);
            let via: C = b
                .ghat_entries(u)
                .iter()
                .map(|&(a, gh)| gh.conj() * x[a])
                .sum();
            assert!(
                (direct - via).norm() <= 1e-9 * direct.norm().max(1.0),
                "{direct} {via}"
            );
        }
        // power two ways
        let direct = norm2(&q);
        let via: f64 = (0..b.r)
            .map(|j| {
                b.metric_row(j)
                    .iter()
                    .map(|&(a, r)| r * x[a])
                    .sum::<C>()
                    .norm_sqr()
            })
            .sum();
        assert!(
            (direct - via).abs() <= 1e-9 * direct.max(1e-12),
            "{direct} {via}"
        );
        // coordinates round trip, projection idempotent and never longer
        let back = b.to_coords(&q);
        for (a, c) in x.iter().zip(&back) {
            assert!((a - c).norm() <= 1e-9 * a.norm().max(1.0));
        }
        let mut rng2 = ChaCha8Rng::seed_from_u64(seed + 1);
        let any: Vec<C> = (0..g[0].len())
            .map(|_| C::new(rng2.gen::<f64>(), rng2.gen::<f64>()))
            .collect();
        let p = b.project(&any);
        assert!(norm2(&p) <= norm2(&any) * (1.0 + 1e-12));
        for gu in g {
            let (s0, s1) = (dot_h(gu, &any), dot_h(gu, &p));
            assert!((s0 - s1).norm() <= 1e-9 * s0.norm().max(1.0));
        }
    }

    #[test]
    fn channel_coordinates_preserve_signals_and_power() {
        for seed in 0..5 {
            check(&random(4, 4, seed), BasisKind::Channel, seed);
            check(&random(3, 8, seed), BasisKind::Channel, seed);
        }
    }

    #[test]
    fn orthonormal_basis_for_parallel_or_too_many_channels() {
        // parallel channels (the `paper` model): rank 1
        let g: Vec<Vec<C>> = (1..=3)
            .map(|d| vec![C::new(1.0 / d as f64, 0.0); 4])
            .collect();
        let b = Basis::new(&g);
        assert_eq!(b.r, 1);
        check(&g, BasisKind::Orthonormal, 9);
        // K > M: full space
        let g = random(6, 3, 3);
        assert_eq!(Basis::new(&g).r, 3);
        check(&g, BasisKind::Orthonormal, 4);
    }
}
