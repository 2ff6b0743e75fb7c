//! The SCA subproblem (eq 30) and the SCA loop (Algorithm 2) for one slot and one start.
//!
//! Every achievable rate is a "link": stream `s` decoded by user `u` with interference from the
//! streams `I` and CSIT-error noise from the streams `E` (undecoded streams incl. `s`). For each
//! link the subproblem carries (eqs 23-26)
//! * a rate alpha with theta >= 2^alpha (24a/26b) as an exponential cone,
//! * the interference-plus-noise xi >= sum_I |g^H q_i|^2 + s sum_E ||q_i||^2 + 1 (25b/26d) as a
//!   rotated second-order cone,
//! * theta - 1 <= first-order lower bound of |g^H q_s|^2 / xi at the current point (28-29).
//!
//! Per-iteration scaling (the numerics note of the issue): q_s = a_s x_s with a_s the current
//! amplitude of stream s, xi = xi^n y and theta = (1 + SINR^n) th, so that the conic solver sees
//! O(1) numbers even at 90 dB SNR. The sparsity pattern never changes between iterations, so the
//! Clarabel solver is set up once per start and updated with `update_q/A/b`.
//!
//! Phase 1 (feasibility) maximises the smallest demand slack t (C0 absent); phase 2 maximises C0
//! (Algorithm 2) from the feasible point phase 1 found. Both phases use one sparsity pattern.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use num_complex::Complex64 as C;

use crate::basis::Basis;
use crate::error::DownlinkError;
use crate::linalg::{dot_h, norm2};
use crate::problem::{NormalizedProblem, Scheme};
use crate::rates::noma_order;
use crate::settings::{RateCone, SolverSettings};

const BIG: f64 = 1e3;
const LN2: f64 = std::f64::consts::LN_2;
/// Floor of the per-stream scaling amplitude (normalised units, power budget 1).
const AMP_FLOOR: f64 = 1e-4;

/// One decoding link: stream `stream` decoded by `user`.
#[derive(Debug, Clone)]
pub(crate) struct Link {
    pub stream: usize,
    pub user: usize,
    pub interferers: Vec<usize>,
    pub error_streams: Vec<usize>,
    /// NOMA: whose demand this link's rate must carry.
    pub demand_of: usize,
    /// RS/MU-LP common links: (private link of the same user, that user's private stream).
    /// The common interference is then written as xi^c >= xi^p + |g^H q_u|^2 + s ||q_c||^2,
    /// which equals 26d but repeats none of the private-interference rows (about half the
    /// nonzeros of the subproblem).
    pub chain: Option<(usize, usize)>,
}

/// Streams and links of a scheme.
#[derive(Debug, Clone)]
pub(crate) struct Structure {
    pub scheme: Scheme,
    pub k: usize,
    pub n_streams: usize,
    pub links: Vec<Link>,
    /// Coordinates of the precoders in the subproblem (q_s = T x_s, see `basis`).
    pub basis: Basis,
}

impl Structure {
    pub fn new(np: &NormalizedProblem) -> Self {
        let k = np.k();
        match np.scheme {
            Scheme::Rsma | Scheme::Mulp => {
                let mut links = Vec::with_capacity(2 * k);
                let privates: Vec<usize> = (1..=k).collect();
                for u in 0..k {
                    links.push(Link {
                        stream: 0,
                        user: u,
                        interferers: privates.clone(),
                        error_streams: (0..=k).collect(),
                        demand_of: u,
                        chain: Some((k + u, 1 + u)),
                    });
                }
                for u in 0..k {
                    links.push(Link {
                        stream: 1 + u,
                        user: u,
                        interferers: privates.iter().cloned().filter(|&i| i != 1 + u).collect(),
                        error_streams: privates.clone(),
                        demand_of: u,
                        chain: None,
                    });
                }
                Structure {
                    scheme: np.scheme,
                    k,
                    n_streams: k + 1,
                    links,
                    basis: Basis::new(&np.g),
                }
            }
            Scheme::Noma => {
                let order = noma_order(&np.g);
                let mut links = Vec::new();
                for i in 0..k {
                    for j in i..k {
                        links.push(Link {
                            stream: order[i],
                            user: order[j],
                            interferers: order[i + 1..].to_vec(),
                            error_streams: order[i..].to_vec(),
                            demand_of: order[i],
                            chain: None,
                        });
                    }
                }
                Structure {
                    scheme: np.scheme,
                    k,
                    n_streams: k,
                    links,
                    basis: Basis::new(&np.g),
                }
            }
        }
    }

    fn has_split(&self) -> bool {
        self.scheme == Scheme::Rsma
    }
    fn n_split(&self) -> usize {
        if self.has_split() {
            self.k
        } else {
            0
        }
    }
    fn stream_base(&self, s: usize) -> usize {
        1 + self.n_split() + s * (1 + 2 * self.basis.r)
    }
    fn link_base(&self, l: usize) -> usize {
        1 + self.n_split() + self.n_streams * (1 + 2 * self.basis.r) + 2 * l
    }
    fn n_vars(&self) -> usize {
        self.link_base(self.links.len())
    }
    /// Index of the private stream of user u.
    pub fn private_stream(&self, u: usize) -> usize {
        match self.scheme {
            Scheme::Noma => u,
            _ => 1 + u,
        }
    }

    /// Precoders from the subproblem's variables (stream s: q_s = amp_s T x_s).
    fn precoders_from(&self, x: &[f64], amp: &[f64]) -> Vec<Vec<C>> {
        (0..self.n_streams)
            .map(|sidx| {
                let base = self.stream_base(sidx) + 1;
                let xs: Vec<C> = (0..self.basis.r)
                    .map(|a| C::new(x[base + 2 * a], x[base + 2 * a + 1]) * amp[sidx])
                    .collect();
                self.basis.to_precoder(&xs)
            })
            .collect()
    }
}

/// Value of a link at a point: signal g^H q_s, interference-plus-noise xi, SINR.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LinkValue {
    pub signal: C,
    pub xi: f64,
    pub sinr: f64,
}

pub(crate) fn link_value(np: &NormalizedProblem, link: &Link, q: &[Vec<C>]) -> LinkValue {
    let g = &np.g[link.user];
    let signal = dot_h(g, &q[link.stream]);
    let inter: f64 = link
        .interferers
        .iter()
        .map(|&i| dot_h(g, &q[i]).norm_sqr())
        .sum();
    let err: f64 = link.error_streams.iter().map(|&i| norm2(&q[i])).sum();
    let xi = inter + np.err_var[link.user] * err + 1.0;
    LinkValue {
        signal,
        xi,
        sinr: signal.norm_sqr() / xi,
    }
}

/// Objective C0 (bit/s/Hz) at a point with the best split, and whether the demands (plus
/// `margin`) are met. RS: C0 = min_k R^c_k - sum_k max(0, R^th_k + margin - R^p_k).
pub(crate) fn point_objective(
    st: &Structure,
    np: &NormalizedProblem,
    q: &[Vec<C>],
    margin: f64,
) -> (f64, bool) {
    let rates: Vec<f64> = st
        .links
        .iter()
        .map(|l| (1.0 + link_value(np, l, q).sinr).log2())
        .collect();
    let k = st.k;
    match st.scheme {
        Scheme::Rsma => {
            let rc = rates[..k].iter().cloned().fold(f64::INFINITY, f64::min);
            let split: f64 = (0..k)
                .map(|u| (np.rth[u] + margin - rates[k + u]).max(0.0))
                .sum();
            let c0 = rc - split;
            (c0, c0 >= 0.0)
        }
        Scheme::Mulp => {
            let rc = rates[..k].iter().cloned().fold(f64::INFINITY, f64::min);
            let ok = (0..k).all(|u| rates[k + u] >= np.rth[u] + margin);
            (rc, ok)
        }
        Scheme::Noma => {
            let c0 = st
                .links
                .iter()
                .zip(&rates)
                .map(|(l, r)| r - np.rth[l.demand_of] - margin)
                .fold(f64::INFINITY, f64::min);
            (c0, c0 >= 0.0)
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Phase {
    /// Maximise the smallest demand slack.
    Feasibility,
    /// Maximise C0 (Algorithm 2).
    Objective,
}

/// The conic data of one subproblem.
struct ConicData {
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    amp: Vec<f64>,
}

struct Triplets {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, val: f64) {
        self.i.push(row);
        self.j.push(col);
        self.v.push(val);
    }
    fn row(&mut self, b: f64) -> usize {
        self.b.push(b);
        self.b.len() - 1
    }
}

/// Build eq 30 (one slot) around the point `q`. `penalty[u]` is the linear cost on user u's
/// private-stream power (the Q_h Gamma-hat term of 20a, in bit/s/Hz per unit of normalised power).
fn build(
    st: &Structure,
    np: &NormalizedProblem,
    q: &[Vec<C>],
    phase: Phase,
    penalty: &[f64],
    margin: f64,
    rate_cone: RateCone,
) -> ConicData {
    let k = st.k;
    let n = st.n_vars();
    let amp: Vec<f64> = q.iter().map(|v| norm2(v).sqrt().max(AMP_FLOOR)).collect();
    let vals: Vec<LinkValue> = st.links.iter().map(|l| link_value(np, l, q)).collect();
    let mut t = Triplets {
        i: Vec::new(),
        j: Vec::new(),
        v: Vec::new(),
        b: Vec::new(),
    };
    let mut cones = Vec::new();
    let obj = 0usize;
    let split = |u: usize| 1 + u;
    let pi = |s: usize| st.stream_base(s);
    let xr = |s: usize, a: usize| st.stream_base(s) + 1 + 2 * a;
    let xim = |s: usize, a: usize| st.stream_base(s) + 2 + 2 * a;
    let alpha = |l: usize| st.link_base(l);
    let yv = |l: usize| st.link_base(l) + 1;

    // ---- nonnegative rows: b - A v >= 0 ----
    let p2 = phase == Phase::Objective;
    // C0 >= 0 (19e) in phase 2; NOMA's C0 is the (free) smallest slack.
    let r = t.row(if p2 && st.scheme != Scheme::Noma {
        0.0
    } else {
        BIG
    });
    t.push(r, obj, -1.0);
    if st.has_split() {
        for u in 0..k {
            let r = t.row(0.0); // C_k >= 0 (19e)
            t.push(r, split(u), -1.0);
        }
    }
    // power budget (19f): sum_s ||q_s||^2 = sum_s a_s^2 pi_s <= 1. pi_s is the stream power in
    // units of its current a_s^2, so it is O(1) however weak the stream: in absolute units a
    // stream at 1e-6 of the budget met error coefficients up to 5e5 in the interference rows,
    // and Clarabel needed 25-32 interior-point iterations instead of 12-16.
    let r = t.row(1.0);
    for s in 0..st.n_streams {
        t.push(r, pi(s), amp[s] * amp[s]);
    }
    // first-order bounds (28-29): th <= 1/v + (S/v)(2 Re(w^H x) - y). theta appears only here
    // and in its rate cone, so it is not a variable: the cone takes this affine bound directly
    // (th is at its bound at any optimum, as a larger theta only loosens the cone).
    let first_order: Vec<(f64, Vec<(usize, f64)>)> = st
        .links
        .iter()
        .zip(&vals)
        .enumerate()
        .map(|(l, (link, val))| {
            let s_n = val.sinr;
            let v_n = 1.0 + s_n;
            let u2 = val.signal.norm_sqr();
            let coef = s_n / v_n;
            let mut terms = Vec::new();
            for (a, gh) in st.basis.ghat_entries(link.user) {
                let w = if u2 > 0.0 && s_n > 1e-14 {
                    gh * val.signal * (amp[link.stream] / u2)
                } else {
                    C::new(0.0, 0.0)
                };
                // entries of A in s = b - A v
                terms.push((xr(link.stream, a), -2.0 * coef * w.re));
                terms.push((xim(link.stream, a), -2.0 * coef * w.im));
            }
            terms.push((yv(l), coef));
            (1.0 / v_n, terms)
        })
        .collect();
    // rate rows (19b, 19d / 23a, 26a)
    match st.scheme {
        Scheme::Rsma | Scheme::Mulp => {
            for u in 0..k {
                // C0 + sum_j C_j <= alpha^c_u
                let r = t.row(0.0);
                t.push(r, obj, if p2 { 1.0 } else { 0.0 });
                if st.has_split() {
                    for j in 0..k {
                        t.push(r, split(j), 1.0);
                    }
                }
                t.push(r, alpha(u), -1.0);
            }
            for u in 0..k {
                // C_u + alpha_u >= R^th_u (+ t in phase 1)
                let r = t.row(-(np.rth[u] + if p2 { margin } else { 0.0 }));
                if st.has_split() {
                    t.push(r, split(u), -1.0);
                }
                t.push(r, alpha(k + u), -1.0);
                t.push(r, obj, if p2 { 0.0 } else { 1.0 });
            }
        }
        Scheme::Noma => {
            for (l, link) in st.links.iter().enumerate() {
                // alpha_l >= R^th + C0 (the model rides in every stream)
                let r = t.row(-(np.rth[link.demand_of] + margin));
                t.push(r, obj, 1.0);
                t.push(r, alpha(l), -1.0);
            }
        }
    }
    // links without interferers: y - e sum_E pi - 1/xi >= 0 as a plain row
    for (l, (link, val)) in st.links.iter().zip(&vals).enumerate() {
        if link.interferers.is_empty() {
            let e = np.err_var[link.user] / val.xi;
            let r = t.row(-1.0 / val.xi);
            t.push(r, yv(l), -1.0);
            for &s in &link.error_streams {
                t.push(r, pi(s), e * amp[s] * amp[s]);
            }
        }
    }
    let n_nonneg = t.b.len();
    cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));

    // ---- stream powers: a_s^2 pi_s >= ||q_s||^2 = a_s^2 ||R x_s||^2, i.e. pi_s >= ||R x_s||^2 ----
    let rdim = st.basis.r;
    for s in 0..st.n_streams {
        let r0 = t.row(1.0);
        t.push(r0, pi(s), -1.0);
        let r1 = t.row(-1.0);
        t.push(r1, pi(s), -1.0);
        for j in 0..rdim {
            // (R x)_j = sum_a R_ja x_a, real and imaginary parts
            let rre = t.row(0.0);
            let rim = t.row(0.0);
            for (a, rja) in st.basis.metric_row(j) {
                let c = -2.0;
                t.push(rre, xr(s, a), c * rja.re);
                t.push(rre, xim(s, a), -c * rja.im);
                t.push(rim, xim(s, a), c * rja.re);
                t.push(rim, xr(s, a), c * rja.im);
            }
        }
        cones.push(SupportedConeT::SecondOrderConeT(2 + 2 * rdim));
    }

    // ---- interference (25b/26d): y - e sum_E pi - 1/xi >= sum_I |c g^H x_i|^2 ----
    // (chained common links: y - r y_p - e pi_c >= |c g^H x_u|^2 with r = xi_p^n / xi^n)
    for (l, (link, val)) in st.links.iter().zip(&vals).enumerate() {
        if link.interferers.is_empty() {
            continue;
        }
        let e = np.err_var[link.user] / val.xi;
        let (d, errs, inters, chain): (f64, &[usize], Vec<usize>, Option<(usize, f64)>) =
            match link.chain {
                Some((pl, ps)) => (
                    0.0,
                    &link.error_streams[..1],
                    vec![ps],
                    Some((pl, vals[pl].xi / val.xi)),
                ),
                None => (
                    1.0 / val.xi,
                    &link.error_streams[..],
                    link.interferers.clone(),
                    None,
                ),
            };
        for off in [1.0, -1.0] {
            let r = t.row(off - d);
            t.push(r, yv(l), -1.0);
            for &s in errs {
                t.push(r, pi(s), e * amp[s] * amp[s]);
            }
            if let Some((pl, ratio)) = chain {
                t.push(r, yv(pl), ratio);
            }
        }
        let gh = st.basis.ghat_entries(link.user);
        for &i in &inters {
            let c = 2.0 * amp[i] / val.xi.sqrt();
            let rre = t.row(0.0);
            let rim = t.row(0.0);
            for &(a, g) in &gh {
                // conj(g) x = (gr xr + gi xi) + j (gr xi - gi xr)
                t.push(rre, xr(i, a), -c * g.re);
                t.push(rre, xim(i, a), -c * g.im);
                t.push(rim, xim(i, a), -c * g.re);
                t.push(rim, xr(i, a), c * g.im);
            }
        }
        cones.push(SupportedConeT::SecondOrderConeT(2 + 2 * inters.len()));
    }

    // ---- rate cones: theta >= 2^alpha (24a/26b), theta = v th replaced by its bound ----
    for (l, (val, (b0, terms))) in vals.iter().zip(&first_order).enumerate() {
        let ln_v = (1.0 + val.sinr).ln();
        match rate_cone {
            RateCone::Exponential | RateCone::Auto => {
                // th >= exp(ln2 alpha - ln v), exactly 24a/26b in the scaled variables
                let r = t.row(-ln_v);
                t.push(r, alpha(l), -LN2);
                t.row(1.0);
                let r = t.row(*b0);
                for &(c, v) in terms {
                    t.push(r, c, v);
                }
                cones.push(SupportedConeT::ExponentialConeT());
            }
            RateCone::SecondOrder => {
                // ln(v th) >= ln v + 1 - 1/th (tight at th = 1), so
                // th * w >= 1 with w = 1 + ln v - ln2 alpha, a rotated SOC:
                // ||(th - w, 2)|| <= th + w
                let r = t.row(b0 + 1.0 + ln_v);
                for &(c, v) in terms {
                    t.push(r, c, v);
                }
                t.push(r, alpha(l), LN2);
                let r = t.row(b0 - 1.0 - ln_v);
                for &(c, v) in terms {
                    t.push(r, c, v);
                }
                t.push(r, alpha(l), -LN2);
                t.row(2.0);
                cones.push(SupportedConeT::SecondOrderConeT(3));
            }
        }
    }

    let mrows = t.b.len();
    let a = CscMatrix::new_from_triplets(mrows, n, t.i, t.j, t.v);
    let mut qv = vec![0.0; n];
    qv[obj] = -1.0;
    if p2 {
        for u in 0..k {
            let s = st.private_stream(u);
            qv[pi(s)] += penalty[u] * amp[s] * amp[s];
        }
    }
    ConicData {
        q: qv,
        a,
        b: t.b,
        cones,
        amp,
    }
}

/// One logged SCA iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationLog {
    /// 1 = feasibility phase (value = smallest demand slack, bit/s/Hz),
    /// 2 = objective phase (value = C0 minus penalty, bit/s/Hz, from scratch).
    pub phase: u8,
    /// Objective value after the iteration.
    pub value: f64,
}

/// Result of the SCA from one start.
#[derive(Debug, Clone)]
pub(crate) struct ScaRun {
    pub q: Vec<Vec<C>>,
    /// C0 - penalty (bit/s/Hz) at `q`, from scratch.
    pub objective: f64,
    pub feasible: bool,
    pub iterations: usize,
    pub log: Vec<IterationLog>,
    /// Set when the start failed for a reason other than infeasibility.
    pub failure: Option<String>,
}

fn conic_settings(s: &SolverSettings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(s.conic_max_iter)
        .tol_gap_abs(s.conic_tolerance)
        .tol_gap_rel(s.conic_tolerance)
        .tol_feas(s.conic_tolerance)
        .iterative_refinement_max_iter(s.conic_refinement_max_iter)
        .iterative_refinement_reltol(s.conic_refinement_reltol)
        .equilibrate_enable(s.conic_equilibrate)
        .build()
        .expect("static Clarabel settings are valid")
}

/// From-scratch (C0, demands met, penalised objective) of a candidate.
fn evaluate_point(
    st: &Structure,
    np: &NormalizedProblem,
    q: &[Vec<C>],
    margin: f64,
    penalty: &[f64],
) -> (f64, bool, f64) {
    let (c0, feasible) = point_objective(st, np, q, margin);
    (c0, feasible, penalised(st, q, c0, penalty))
}

fn penalised(st: &Structure, q: &[Vec<C>], c0: f64, penalty: &[f64]) -> f64 {
    c0 - (0..st.k)
        .map(|u| penalty[u] * norm2(&q[st.private_stream(u)]))
        .sum::<f64>()
}

/// Run Algorithm 2 (with the feasibility phase in front) from `start`.
pub(crate) fn run(
    st: &Structure,
    np: &NormalizedProblem,
    start: Vec<Vec<C>>,
    penalty: &[f64],
    settings: &SolverSettings,
    cache: &mut SolverCache,
) -> Result<ScaRun, DownlinkError> {
    run_inner(st, np, start, penalty, settings, false, cache)
}

/// A Clarabel solver kept between SCA runs of one structure (same sparsity pattern) to skip
/// the setup. `solve_slot` uses a fresh one per start so that its results do not depend on the
/// start order or the thread count; the latency planner keeps one along each run of slots.
pub(crate) type SolverCache = Option<CachedSolver>;

/// A set-up Clarabel solver and the sparsity pattern (column pointers, row indices) of the
/// constraint matrix it was set up with: `update_A` is only valid for the same pattern, which
/// changes with the basis kind or rank of the channels (or the NOMA order) between slots.
pub(crate) struct CachedSolver {
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    n_rows: usize,
    solver: DefaultSolver<f64>,
}

impl CachedSolver {
    fn fits(&self, a: &CscMatrix<f64>) -> bool {
        self.n_rows == a.m && self.colptr == a.colptr && self.rowval == a.rowval
    }
}

fn status_ok(status: SolverStatus) -> bool {
    matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// Solve one subproblem with the cached solver (set up anew when the pattern changed).
fn solve_cached(
    data: &ConicData,
    settings: &SolverSettings,
    solver: &mut SolverCache,
) -> Result<(SolverStatus, Vec<f64>), DownlinkError> {
    let need_new = !solver.as_ref().is_some_and(|c| c.fits(&data.a));
    if need_new {
        let p = CscMatrix::<f64>::zeros((data.q.len(), data.q.len()));
        let s = DefaultSolver::new(
            &p,
            &data.q,
            &data.a,
            &data.b,
            &data.cones,
            conic_settings(settings),
        )
        .map_err(|e| DownlinkError::Solver(e.to_string()))?;
        *solver = Some(CachedSolver {
            colptr: data.a.colptr.clone(),
            rowval: data.a.rowval.clone(),
            n_rows: data.a.m,
            solver: s,
        });
    } else if let Some(s) = solver.as_mut().map(|c| &mut c.solver) {
        s.update_q(&data.q)
            .and_then(|_| s.update_A(&data.a))
            .and_then(|_| s.update_b(&data.b))
            .map_err(|e| DownlinkError::Solver(format!("data update: {e:?}")))?;
    }
    let s = &mut solver.as_mut().expect("solver set above").solver;
    s.solve();
    Ok((s.solution.status, s.solution.x.clone()))
}

/// The precoders of a subproblem solution, scaled into the budget (solver tolerance).
fn candidate(st: &Structure, x: &[f64], amp: &[f64]) -> Vec<Vec<C>> {
    into_budget(st.precoders_from(x, amp))
}

/// Scale normalised precoders whose total power exceeds the budget (1) back onto it.
fn into_budget(mut q: Vec<Vec<C>>) -> Vec<Vec<C>> {
    let total: f64 = q.iter().map(|v| norm2(v)).sum();
    if total > 1.0 {
        let f = total.sqrt();
        q.iter_mut()
            .for_each(|v| v.iter_mut().for_each(|c| *c /= f));
    }
    q
}

/// Largest extrapolation factor: beta doubles after each successful extrapolation (from 1) and
/// falls back to 1 after a failed one (4, 8, 16 and 64 measured alike on the study cases).
const EXTRAPOLATION_MAX: f64 = 8.0;

/// `q + beta (q - prev)`, scaled into the power budget.
fn extrapolate(prev: &[Vec<C>], q: &[Vec<C>], beta: f64) -> Vec<Vec<C>> {
    into_budget(
        q.iter()
            .zip(prev)
            .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x + (x - y) * beta).collect())
            .collect(),
    )
}

fn run_inner(
    st: &Structure,
    np: &NormalizedProblem,
    start: Vec<Vec<C>>,
    penalty: &[f64],
    settings: &SolverSettings,
    stop_at_feasible: bool,
    solver: &mut SolverCache,
) -> Result<ScaRun, DownlinkError> {
    let margin = settings.demand_margin;
    // Components outside range(H) only cost power: drop them (never lowers a rate).
    // Power budget: scale a start that exceeds it (starts are built to use it exactly).
    let mut q = into_budget(start.iter().map(|v| st.basis.project(v)).collect());
    let (c0, feas) = point_objective(st, np, &q, margin);
    let mut phase = if feas || st.scheme == Scheme::Noma {
        Phase::Objective
    } else {
        Phase::Feasibility
    };
    let mut value = if phase == Phase::Objective {
        penalised(st, &q, c0, penalty)
    } else {
        f64::NEG_INFINITY
    };
    let mut log = Vec::new();
    let mut iterations = 0;
    let mut failure = None;
    // with equilibration off: the settings with it on and their own solver, once this run
    // has needed them
    let eq_settings = SolverSettings {
        conic_equilibrate: true,
        ..settings.clone()
    };
    let mut equilibrated: Option<SolverCache> = None;
    let mut beta = 1.0;
    for it in 0..settings.max_sca_iterations {
        let data = build(
            st,
            np,
            &q,
            phase,
            penalty,
            margin,
            settings.rate_cone.resolve(st.scheme),
        );
        let (mut status, mut x) = match equilibrated.as_mut() {
            Some(eq_solver) => solve_cached(&data, &eq_settings, eq_solver)?,
            None => solve_cached(&data, settings, solver)?,
        };
        // from-scratch evaluation of a candidate: (C0, demands met, penalised objective, and
        // whether phase 2 may accept it: demands met (NOMA: always) and no lower objective)
        let judge = |qn: &[Vec<C>]| {
            let (c0n, feasn, vn) = evaluate_point(st, np, qn, margin, penalty);
            let acceptable =
                (st.scheme == Scheme::Noma || feasn) && vn >= value - 1e-9 * value.abs().max(1.0);
            (c0n, feasn, vn, acceptable)
        };
        let mut qn = candidate(st, &x, &data.amp);
        let mut judged = judge(&qn);
        // Without equilibration a badly scaled subproblem can end inaccurate (a step the
        // from-scratch rates reject): retry it with equilibration, and keep equilibrating
        // for the rest of this run.
        if !settings.conic_equilibrate && equilibrated.is_none() {
            let rejected = !status_ok(status) || (phase == Phase::Objective && !judged.3);
            if rejected {
                let mut fresh = None;
                (status, x) = solve_cached(&data, &eq_settings, &mut fresh)?;
                qn = candidate(st, &x, &data.amp);
                judged = judge(&qn);
                equilibrated = Some(fresh);
            }
        }
        iterations = it + 1;
        if !status_ok(status) {
            if it == 0 || phase == Phase::Feasibility {
                failure = Some(format!(
                    "conic subproblem status {status:?} at SCA iteration {}",
                    it + 1
                ));
            }
            break;
        }
        let (c0n, feasn, vn, acceptable) = judged;
        match phase {
            Phase::Feasibility => {
                let slack = x[0];
                log.push(IterationLog {
                    phase: 1,
                    value: slack,
                });
                let prev = value;
                q = qn;
                if feasn {
                    phase = Phase::Objective;
                    value = penalised(st, &q, c0n, penalty);
                    log.push(IterationLog { phase: 2, value });
                    if stop_at_feasible {
                        break;
                    }
                } else {
                    value = slack;
                    if (slack - prev).abs() <= settings.tolerance * slack.abs().max(1.0) {
                        break; // converged without reaching feasibility
                    }
                }
            }
            Phase::Objective => {
                if !acceptable {
                    break; // numerical trouble: keep the last good point
                }
                let done = (vn - value).abs() <= settings.tolerance * vn.abs().max(1.0);
                let prev_q = std::mem::replace(&mut q, qn);
                value = vn;
                // Extrapolation (accepted only if it helps, so the SCA stays monotone and every
                // iterate feasible; the next surrogate is built at the accepted point): on the
                // slow linear tails of hard cases the steps keep one direction.
                if !done && settings.extrapolation {
                    let qe = extrapolate(&prev_q, &q, beta);
                    let (_, feas_e, ve) = evaluate_point(st, np, &qe, margin, penalty);
                    if (st.scheme == Scheme::Noma || feas_e) && ve > value {
                        q = qe;
                        value = ve;
                        beta = (2.0 * beta).min(EXTRAPOLATION_MAX);
                    } else {
                        beta = 1.0;
                    }
                }
                log.push(IterationLog { phase: 2, value });
                if done {
                    break;
                }
            }
        }
    }
    let (c0, feasible) = point_objective(st, np, &q, 0.0);
    let feasible = feasible && phase == Phase::Objective && failure.is_none();
    Ok(ScaRun {
        objective: if feasible {
            penalised(st, &q, c0, penalty)
        } else {
            f64::NEG_INFINITY
        },
        q,
        feasible,
        iterations,
        log,
        failure,
    })
}

/// Phase 1 only: move `start` to a point meeting the demands (None if phase 1 stalls).
pub(crate) fn feasible_point(
    st: &Structure,
    np: &NormalizedProblem,
    start: Vec<Vec<C>>,
    settings: &SolverSettings,
) -> Result<Option<Vec<Vec<C>>>, DownlinkError> {
    let (_, feas) = point_objective(st, np, &start, settings.demand_margin);
    if feas {
        return Ok(Some(start));
    }
    let zero = vec![0.0; st.k];
    let r = run_inner(st, np, start, &zero, settings, true, &mut None)?;
    Ok(r.feasible.then_some(r.q))
}

/// The joint SCA over several slots: maximise sum_t w_t C0(t) with all slots' subproblems
/// stacked into one conic problem per iteration (used to cross-check the latency
/// decomposition). `starts` must meet the demands. Returns per-slot points and C0 (bit/s/Hz).
pub(crate) fn run_joint(
    blocks: &[(Structure, NormalizedProblem)],
    starts: Vec<Vec<Vec<C>>>,
    weights: &[f64],
    settings: &SolverSettings,
) -> Result<Option<(Vec<Vec<Vec<C>>>, Vec<f64>)>, DownlinkError> {
    let margin = settings.demand_margin;
    let zero: Vec<Vec<f64>> = blocks.iter().map(|(st, _)| vec![0.0; st.k]).collect();
    let mut pts = starts;
    let eval = |pts: &[Vec<Vec<C>>]| -> (Vec<f64>, bool) {
        let mut ok = true;
        let v = blocks
            .iter()
            .zip(pts)
            .map(|((st, np), q)| {
                let (c0, f) = point_objective(st, np, q, margin);
                ok &= f;
                c0
            })
            .collect();
        (v, ok)
    };
    let total = |c: &[f64]| c.iter().zip(weights).map(|(a, w)| a * w).sum::<f64>();
    let (mut c0s, ok) = eval(&pts);
    if !ok {
        return Ok(None);
    }
    let mut value = total(&c0s);
    for _ in 0..settings.max_sca_iterations {
        let datas: Vec<ConicData> = blocks
            .iter()
            .zip(&pts)
            .zip(&zero)
            .map(|(((st, np), q), z)| {
                build(
                    st,
                    np,
                    q,
                    Phase::Objective,
                    z,
                    margin,
                    settings.rate_cone.resolve(st.scheme),
                )
            })
            .collect();
        let n: usize = datas.iter().map(|d| d.q.len()).sum();
        let mrows: usize = datas.iter().map(|d| d.b.len()).sum();
        let (mut ii, mut jj, mut vv, mut b, mut qv, mut cones) = (
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        );
        let (mut roff, mut coff) = (0, 0);
        for (d, w) in datas.iter().zip(weights) {
            for col in 0..d.a.n {
                for p in d.a.colptr[col]..d.a.colptr[col + 1] {
                    ii.push(roff + d.a.rowval[p]);
                    jj.push(coff + col);
                    vv.push(d.a.nzval[p]);
                }
            }
            b.extend_from_slice(&d.b);
            qv.extend(d.q.iter().map(|x| x * w));
            cones.extend(d.cones.iter().cloned());
            roff += d.b.len();
            coff += d.q.len();
        }
        let a = CscMatrix::new_from_triplets(mrows, n, ii, jj, vv);
        let p = CscMatrix::<f64>::zeros((n, n));
        let mut s = DefaultSolver::new(&p, &qv, &a, &b, &cones, conic_settings(settings))
            .map_err(|e| DownlinkError::Solver(e.to_string()))?;
        s.solve();
        if !matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            break;
        }
        let mut off = 0;
        let mut new_pts = Vec::with_capacity(blocks.len());
        for ((st, _), d) in blocks.iter().zip(&datas) {
            let x = &s.solution.x[off..off + d.q.len()];
            let mut qn = st.precoders_from(x, &d.amp);
            let tot: f64 = qn.iter().map(|v| norm2(v)).sum();
            if tot > 1.0 {
                let f = tot.sqrt();
                qn.iter_mut()
                    .for_each(|v| v.iter_mut().for_each(|c| *c /= f));
            }
            new_pts.push(qn);
            off += d.q.len();
        }
        // accept block by block: a block whose step breaks a demand or lowers its C0
        // (solver tolerance) keeps its point, as the per-slot SCA would stop there
        let mut any = false;
        for (bi, ((st, np), qn)) in blocks.iter().zip(new_pts).enumerate() {
            let (c0n, okn) = point_objective(st, np, &qn, margin);
            if okn && c0n >= c0s[bi] - 1e-9 * c0s[bi].abs().max(1.0) {
                pts[bi] = qn;
                c0s[bi] = c0n;
                any = true;
            }
        }
        let vn = total(&c0s);
        let done = !any || (vn - value).abs() <= settings.tolerance * vn.abs().max(1.0);
        value = vn;
        if done {
            break;
        }
    }
    Ok(Some((pts, c0s)))
}
