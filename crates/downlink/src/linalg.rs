//! Small dense complex helpers (K, M <= a few dozen: no BLAS needed).

use num_complex::Complex64 as C;

/// h^H p.
pub fn dot_h(h: &[C], p: &[C]) -> C {
    h.iter().zip(p).map(|(a, b)| a.conj() * b).sum()
}

/// ||v||^2.
pub fn norm2(v: &[C]) -> f64 {
    v.iter().map(|c| c.norm_sqr()).sum()
}

/// v / ||v|| (zero stays zero).
pub fn normalized(v: &[C]) -> Vec<C> {
    let n = norm2(v).sqrt();
    if n > 0.0 {
        v.iter().map(|c| c / n).collect()
    } else {
        v.to_vec()
    }
}

/// Principal eigenvector of sum_k w_k g_k g_k^H by power iteration from `init`.
pub fn principal_eigvec(g: &[Vec<C>], w: &[f64], init: &[C], iters: usize) -> Vec<C> {
    let m = init.len();
    let mut v = normalized(init);
    for _ in 0..iters {
        let mut nv = vec![C::new(0.0, 0.0); m];
        for (gk, &wk) in g.iter().zip(w) {
            let c = dot_h(gk, &v) * wk;
            for (n, x) in nv.iter_mut().zip(gk) {
                *n += x * c;
            }
        }
        let n = norm2(&nv).sqrt();
        if n <= 0.0 {
            break;
        }
        v = nv.iter().map(|c| c / n).collect();
    }
    v
}

/// Solve A x = b for a square complex matrix (row-major n x n) by Gaussian elimination with
/// partial pivoting. Returns None when singular.
pub fn solve(a: &[C], b: &[C], n: usize) -> Option<Vec<C>> {
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| {
            a[i * n + col]
                .norm()
                .partial_cmp(&a[j * n + col].norm())
                .unwrap_or(std::cmp::Ordering::Equal)
        })?;
        if a[piv * n + col].norm() == 0.0 {
            return None;
        }
        if piv != col {
            for j in 0..n {
                a.swap(piv * n + j, col * n + j);
            }
            b.swap(piv, col);
        }
        let d = a[col * n + col];
        for i in col + 1..n {
            let f = a[i * n + col] / d;
            if f == C::new(0.0, 0.0) {
                continue;
            }
            for j in col..n {
                let t = a[col * n + j];
                a[i * n + j] -= f * t;
            }
            let t = b[col];
            b[i] -= f * t;
        }
    }
    let mut x = vec![C::new(0.0, 0.0); n];
    for i in (0..n).rev() {
        let mut s = b[i];
        for j in i + 1..n {
            s -= a[i * n + j] * x[j];
        }
        x[i] = s / a[i * n + i];
    }
    Some(x)
}

/// Regularised zero-forcing directions: columns of G (G^H G + lambda I)^-1, normalised.
/// `g[k]` is user k's channel (a column of G).
pub fn rzf_directions(g: &[Vec<C>], lambda: f64) -> Vec<Vec<C>> {
    let k = g.len();
    let m = g[0].len();
    let mut gram = vec![C::new(0.0, 0.0); k * k];
    for i in 0..k {
        for j in 0..k {
            gram[i * k + j] = dot_h(&g[i], &g[j]);
        }
        gram[i * k + i] += lambda;
    }
    (0..k)
        .map(|col| {
            let mut e = vec![C::new(0.0, 0.0); k];
            e[col] = C::new(1.0, 0.0);
            match solve(&gram, &e, k) {
                Some(c) => {
                    let mut v = vec![C::new(0.0, 0.0); m];
                    for (gi, ci) in g.iter().zip(&c) {
                        for (vv, x) in v.iter_mut().zip(gi) {
                            *vv += x * ci;
                        }
                    }
                    normalized(&v)
                }
                None => normalized(&g[col]),
            }
        })
        .collect()
}
