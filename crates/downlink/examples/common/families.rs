//! Generated case families of the start-count study (issue 10; docs/design/downlink.md,
//! "Start count"): the four families of the issue plus a random mix over channel models,
//! geometries, K, M, eps and demands. Seeded (ChaCha8), so every run builds the same cases.
#![allow(dead_code)] // each example uses part of this module

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rsma_downlink::channel::{channels_from_positions, ChannelModel, Pose};
use rsma_downlink::{Complex64 as C, Scheme, SlotProblem};

pub const BANDWIDTH: f64 = 5e6;
pub const NOISE_PSD: f64 = -174.0;
pub const POWER_DBM: f64 = 25.0;

/// One generated case.
pub struct Case {
    pub family: &'static str,
    pub label: String,
    pub problem: SlotProblem,
}

/// Single-user capacity of follower k at the full budget (bit/s), the unit of the demands.
pub fn capacity_bps(h: &[C]) -> f64 {
    let p = SlotProblem::new(
        Scheme::Mulp,
        BANDWIDTH,
        NOISE_PSD,
        POWER_DBM,
        vec![h.to_vec()],
        vec![0.0],
    );
    let g2: f64 = h.iter().map(|c| c.norm_sqr()).sum();
    BANDWIDTH * (1.0 + p.power_w() * g2 / p.noise_power_w()).log2()
}

/// A slot with demands `frac` of each follower's single-user capacity and CSIT errors `eps`.
pub fn problem(scheme: Scheme, h: Vec<Vec<C>>, frac: &[f64], eps: Vec<f64>) -> SlotProblem {
    let rth = h
        .iter()
        .zip(frac)
        .map(|(hk, f)| f * capacity_bps(hk))
        .collect();
    let mut p = SlotProblem::new(scheme, BANDWIDTH, NOISE_PSD, POWER_DBM, h, rth);
    p.csit_error = eps;
    p
}

/// Rows of three lanes (3.7 m apart) behind the LV, `spacing` m between rows, jittered.
pub fn platoon_positions(
    k: usize,
    spacing: f64,
    jitter: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<(f64, f64)> {
    (0..k)
        .map(|i| {
            let row = (i / 3) as f64 + 1.0;
            let lane = [0.0, 3.7, -3.7][i % 3];
            (
                -spacing * row + jitter * rng.gen_range(-1.0..1.0),
                lane + 0.3 * jitter * rng.gen_range(-1.0..1.0),
            )
        })
        .collect()
}

/// Followers in one lane (a single-file platoon), `spacing` m apart.
pub fn lane_positions(
    k: usize,
    spacing: f64,
    jitter: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<(f64, f64)> {
    (0..k)
        .map(|i| {
            (
                -spacing * (i as f64 + 1.0) + jitter * rng.gen_range(-1.0..1.0),
                0.2 * jitter * rng.gen_range(-1.0..1.0),
            )
        })
        .collect()
}

fn channels(fvs: &[(f64, f64)], m: usize, model: ChannelModel, seed: u64) -> Vec<Vec<C>> {
    channels_from_positions(Pose::origin(), fvs, m, model, seed).expect("valid positions")
}

/// Family 1 of the issue: 3 x 3 platoon, ULA line of sight, K = 9, M = 8, R^th 5% of capacity,
/// eps = 0, RS and MU-LP.
pub fn platoon_ula(n_geometries: usize) -> Vec<Case> {
    let mut out = Vec::new();
    for s in 0..n_geometries as u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + s);
        let spacing = rng.gen_range(8.0..15.0);
        let fvs = platoon_positions(9, spacing, 0.5, &mut rng);
        let h = channels(&fvs, 8, ChannelModel::UlaLos { mu: 2.0 }, s);
        for scheme in [Scheme::Rsma, Scheme::Mulp] {
            out.push(Case {
                family: "platoon3x3-ula",
                label: format!("platoon3x3-ula-{s}-{}", scheme.name()),
                problem: problem(scheme, h.clone(), &[0.05; 9], vec![0.0; 9]),
            });
        }
    }
    out
}

/// Followers at the same distance `radius` behind the LV (an arc of +-40 degrees): with the
/// Rayleigh model their channels are i.i.d. (same average gain), the hard case for NOMA's
/// decoding order.
pub fn arc_positions(k: usize, radius: f64) -> Vec<(f64, f64)> {
    (0..k)
        .map(|i| {
            let a = (i as f64 / (k.max(2) - 1) as f64 - 0.5) * 80f64.to_radians();
            (-radius * a.cos(), radius * a.sin())
        })
        .collect()
}

/// Family 2: i.i.d. Rayleigh (all followers at 15 m), overloaded (K = 9 > M = 4), NOMA,
/// R^th 5%, eps = 0.
pub fn rayleigh_overloaded(n: usize) -> Vec<Case> {
    rayleigh_iid(n, 9, 4)
}

/// i.i.d. Rayleigh cases with K followers at 15 m and M antennas, NOMA, R^th 5%, eps = 0.
pub fn rayleigh_iid(n: usize, k: usize, m: usize) -> Vec<Case> {
    (0..n as u64)
        .map(|s| {
            let h = channels(
                &arc_positions(k, 15.0),
                m,
                ChannelModel::Rayleigh { mu: 2.0 },
                2000 + s,
            );
            Case {
                family: "rayleigh-overloaded",
                label: format!("rayleigh-k{k}m{m}-{s}-noma"),
                problem: problem(Scheme::Noma, h, &vec![0.05; k], vec![0.0; k]),
            }
        })
        .collect()
}

/// Family 3: three lanes, ULA line of sight, K = 6, M = 8, mixed eps in [0, 0.3], R^th 10%, NOMA.
pub fn lanes_mixed_eps(n: usize) -> Vec<Case> {
    (0..n as u64)
        .map(|s| {
            let mut rng = ChaCha8Rng::seed_from_u64(3000 + s);
            let fvs = platoon_positions(6, rng.gen_range(8.0..15.0), 0.5, &mut rng);
            let eps: Vec<f64> = (0..6).map(|_| rng.gen_range(0.0..0.3)).collect();
            let h = channels(&fvs, 8, ChannelModel::UlaLos { mu: 2.0 }, s);
            Case {
                family: "lanes-mixed-eps",
                label: format!("lanes-k6m8-{s}-noma"),
                problem: problem(Scheme::Noma, h, &[0.1; 6], eps),
            }
        })
        .collect()
}

/// Family 4: three followers merging from three lanes into one over 12 slots (K = 3, M = 4,
/// ULA line of sight, eps = 0.1, R^th 5%), NOMA, each slot a case.
pub fn merging(slots: usize) -> Vec<Case> {
    (0..slots)
        .map(|t| {
            let f = t as f64 / (slots.max(2) - 1) as f64;
            let fvs: Vec<(f64, f64)> = (0..3)
                .map(|i| {
                    (
                        -10.0 * (i as f64 + 1.0) + 0.5 * f,
                        [0.0, 3.7, -3.7][i] * (1.0 - f),
                    )
                })
                .collect();
            let h = channels(&fvs, 4, ChannelModel::UlaLos { mu: 2.0 }, t as u64);
            Case {
                family: "merging",
                label: format!("merging-k3m4-slot{t}-noma"),
                problem: problem(Scheme::Noma, h, &[0.05; 3], vec![0.1; 3]),
            }
        })
        .collect()
}

/// The random mix: channel model (paper, ULA LoS, Rician K = 3, Rayleigh), geometry (three-lane
/// platoon or single lane), K in 2..=12, M in 2..=16, eps in [0, 0.3], demands 5-50% of
/// capacity (one fraction per case), scheme RS, MU-LP or NOMA.
pub fn random_mix(n: usize) -> Vec<Case> {
    (0..n as u64)
        .map(|s| {
            let mut rng = ChaCha8Rng::seed_from_u64(5000 + s);
            let k = rng.gen_range(2..=12usize);
            let m = rng.gen_range(2..=16usize);
            let (mname, model) = match rng.gen_range(0..4) {
                0 => ("paper", ChannelModel::Paper { mu: 2.0 }),
                1 => ("ula", ChannelModel::UlaLos { mu: 2.0 }),
                2 => (
                    "rician",
                    ChannelModel::Rician {
                        mu: 2.0,
                        k_factor: 3.0,
                    },
                ),
                _ => ("rayleigh", ChannelModel::Rayleigh { mu: 2.0 }),
            };
            let spacing = rng.gen_range(8.0..20.0);
            let (gname, fvs) = if rng.gen_bool(0.5) {
                ("platoon", platoon_positions(k, spacing, 1.0, &mut rng))
            } else {
                ("lane", lane_positions(k, spacing, 1.0, &mut rng))
            };
            let eps_max = [0.0, 0.05, 0.3][rng.gen_range(0..3)];
            let eps: Vec<f64> = (0..k).map(|_| rng.gen_range(0.0..=eps_max)).collect();
            // log-uniform demand fraction in [5%, 50%]
            let frac = 0.05 * 10f64.powf(rng.gen_range(0.0..1.0));
            let scheme = [Scheme::Rsma, Scheme::Mulp, Scheme::Noma][rng.gen_range(0..3)];
            let h = channels(&fvs, m, model, 5000 + s);
            Case {
                family: "random-mix",
                label: format!(
                    "mix-{s}-{mname}-{gname}-k{k}m{m}-eps{eps_max}-r{:.0}%-{}",
                    100.0 * frac,
                    scheme.name()
                ),
                problem: problem(scheme, h, &vec![frac; k], eps),
            }
        })
        .collect()
}

/// Small random cases (K 3-6, M 2-6, Rayleigh / Rician / ULA, eps up to 0.3, demands 5-20%),
/// cheap enough for tests.
pub fn small_mix(n: usize) -> Vec<Case> {
    (0..n as u64)
        .map(|s| {
            let mut rng = ChaCha8Rng::seed_from_u64(7000 + s);
            let k = rng.gen_range(3..=6usize);
            let m = rng.gen_range(2..=6usize);
            let (mname, model) = match rng.gen_range(0..3) {
                0 => ("ula", ChannelModel::UlaLos { mu: 2.0 }),
                1 => (
                    "rician",
                    ChannelModel::Rician {
                        mu: 2.0,
                        k_factor: 3.0,
                    },
                ),
                _ => ("rayleigh", ChannelModel::Rayleigh { mu: 2.0 }),
            };
            let fvs = if rng.gen_bool(0.5) {
                platoon_positions(k, rng.gen_range(8.0..20.0), 1.0, &mut rng)
            } else {
                lane_positions(k, rng.gen_range(8.0..20.0), 1.0, &mut rng)
            };
            let eps: Vec<f64> = (0..k).map(|_| rng.gen_range(0.0..=0.3)).collect();
            let frac = 0.05 * 4f64.powf(rng.gen_range(0.0..1.0));
            let scheme = [Scheme::Rsma, Scheme::Mulp, Scheme::Noma][rng.gen_range(0..3)];
            let h = channels(&fvs, m, model, 7000 + s);
            Case {
                family: "small-mix",
                label: format!(
                    "small-{s}-{mname}-k{k}m{m}-r{:.0}%-{}",
                    100.0 * frac,
                    scheme.name()
                ),
                problem: problem(scheme, h, &vec![frac; k], eps),
            }
        })
        .collect()
}

/// All families: 2 x n1 + n2 + n3 + slots + n_mix cases.
pub fn all(n1: usize, n2: usize, n3: usize, slots: usize, n_mix: usize) -> Vec<Case> {
    let mut v = platoon_ula(n1);
    v.extend(rayleigh_overloaded(n2));
    v.extend(lanes_mixed_eps(n3));
    v.extend(merging(slots));
    v.extend(random_mix(n_mix));
    v
}
