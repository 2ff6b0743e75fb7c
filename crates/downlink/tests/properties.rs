//! Property and closed-form tests of the downlink engine (docs/model/downlink.md).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rsma_downlink::channel::{channels_from_positions, ChannelModel, Pose};
use rsma_downlink::latency::{solve_joint_bruteforce, solve_latency_with, LatencyOptions};
use rsma_downlink::minpower::solve_min_power;
use rsma_downlink::{
    montecarlo, rates, solve_slot, Complex64 as C, Scheme, SlotProblem, SolverSettings,
};

const B: f64 = 5e6;
const N0: f64 = -174.0;
const P: f64 = 25.0;

fn rayleigh(k: usize, m: usize, seed: u64, dist: f64) -> Vec<Vec<C>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k)
        .map(|i| {
            let amp = (dist * (1.0 + i as f64)).powf(-2.0);
            (0..m)
                .map(|_| {
                    let re: f64 = StandardNormal.sample(&mut rng);
                    let im: f64 = StandardNormal.sample(&mut rng);
                    C::new(re, im) * (amp / 2f64.sqrt())
                })
                .collect()
        })
        .collect()
}

fn platoon(model: ChannelModel, m: usize) -> Vec<Vec<C>> {
    let fvs = [(-10.0, 0.0), (-20.0, 3.7), (-30.0, -3.7), (-40.0, 0.0)];
    channels_from_positions(
        Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        },
        &fvs,
        m,
        model,
        3,
    )
    .unwrap()
}

fn capacity_bps(p: &SlotProblem, h: &[C]) -> f64 {
    let g2: f64 = h.iter().map(|c| c.norm_sqr()).sum();
    B * (1.0 + p.power_w() * g2 / p.noise_power_w()).log2()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// The reported numbers are what the returned precoders achieve (from scratch).
fn check_consistent(p: &SlotProblem, s: &rsma_downlink::SlotSolution) {
    let pre = s
        .precoders
        .as_ref()
        .expect("feasible solutions carry precoders");
    let r = rates::evaluate(p, pre).unwrap();
    assert!(r.feasible);
    assert!(rel(r.multicast_bps, s.multicast_bps) < 1e-12);
    assert!(
        pre.power_w() <= p.power_w() * (1.0 + 1e-9),
        "power budget (19f)"
    );
    for (got, want) in r.private_bps.iter().zip(&s.private_bps) {
        assert!(rel(*got, *want) < 1e-12);
    }
}

#[test]
fn single_user_closed_form_all_schemes() {
    // K = 1: C0 = log2(1 + P ||h||^2 / sigma^2) B - R^th (MRT, all power on the common/own stream)
    let h = rayleigh(1, 4, 11, 15.0);
    for scheme in [Scheme::Rsma, Scheme::Mulp, Scheme::Noma] {
        for rth in [0.0, 1e6, 5e7] {
            let p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![rth]);
            let s = solve_slot(&p, &SolverSettings::default()).unwrap();
            assert!(s.feasible, "{scheme:?} rth {rth}");
            check_consistent(&p, &s);
            let want = capacity_bps(&p, &h[0]) - rth;
            assert!(
                rel(s.multicast_bps, want) < 1e-4,
                "{scheme:?} rth {rth}: {} vs {want}",
                s.multicast_bps
            );
        }
    }
}

#[test]
fn parallel_channels_multicast_limited_by_weakest() {
    // eq 13 as printed: all channels parallel; without demands the multicast rate is the
    // single-stream rate of the weakest follower.
    let h = platoon(ChannelModel::Paper { mu: 2.0 }, 4);
    for scheme in [Scheme::Rsma, Scheme::Mulp] {
        let p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![0.0; 4]);
        let s = solve_slot(&p, &SolverSettings::default()).unwrap();
        assert!(s.feasible);
        check_consistent(&p, &s);
        let weakest = h
            .iter()
            .map(|x| capacity_bps(&p, x))
            .fold(f64::INFINITY, f64::min);
        assert!(
            rel(s.multicast_bps, weakest) < 1e-4,
            "{scheme:?}: {} vs {weakest}",
            s.multicast_bps
        );
    }
}

#[test]
fn paper_parameters_snr_near_92_db() {
    let h = channels_from_positions(
        Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        },
        &[(-10.0, 0.0)],
        4,
        ChannelModel::Paper { mu: 2.0 },
        0,
    )
    .unwrap();
    let p = SlotProblem::new(Scheme::Rsma, B, N0, P, h.clone(), vec![0.0]);
    let snr_db = 10.0 * (p.power_w() * h[0][0].norm_sqr() / p.noise_power_w()).log10();
    assert!((snr_db - 92.0).abs() < 0.1, "{snr_db}");
}

#[test]
fn raw_physical_scale_converges_monotonically() {
    // 25 dBm, 5 MHz, -174 dBm/Hz, d^-2 at 5-40 m: SNR near 90 dB.
    let fvs = [(-5.0, 0.0), (-15.0, 3.7), (-25.0, 0.0), (-40.0, -3.7)];
    for model in [
        ChannelModel::UlaLos { mu: 2.0 },
        ChannelModel::Rayleigh { mu: 2.0 },
    ] {
        let h = channels_from_positions(
            Pose {
                x: 0.0,
                y: 0.0,
                heading: 0.0,
            },
            &fvs,
            4,
            model,
            5,
        )
        .unwrap();
        for scheme in [Scheme::Rsma, Scheme::Mulp, Scheme::Noma] {
            let p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![2e6; 4]);
            let s = solve_slot(&p, &SolverSettings::default()).unwrap();
            assert!(s.feasible, "{model:?} {scheme:?}");
            check_consistent(&p, &s);
            let obj: Vec<f64> = s
                .log
                .iter()
                .filter(|l| l.phase == 2)
                .map(|l| l.value)
                .collect();
            assert!(!obj.is_empty());
            for w in obj.windows(2) {
                assert!(
                    w[1] >= w[0] - 1e-9 * w[0].abs().max(1.0),
                    "SCA objective decreased: {obj:?}"
                );
            }
            assert!(
                s.iterations < SolverSettings::default().max_sca_iterations,
                "did not converge"
            );
        }
    }
}

#[test]
fn rs_never_below_mulp_on_random_cases() {
    let settings = SolverSettings::default();
    for seed in 0..6u64 {
        let h = rayleigh(3, 3, 100 + seed, 10.0);
        for rth in [1e6, 1.5e7] {
            let mp = SlotProblem::new(Scheme::Mulp, B, N0, P, h.clone(), vec![rth; 3]);
            let rs = mp.with_scheme(Scheme::Rsma);
            let a = solve_slot(&mp, &settings).unwrap();
            let b = solve_slot(&rs, &settings).unwrap();
            if a.feasible {
                assert!(b.feasible);
                assert!(
                    b.multicast_bps >= a.multicast_bps * (1.0 - 1e-9),
                    "seed {seed}: RS {} < MU-LP {}",
                    b.multicast_bps,
                    a.multicast_bps
                );
            }
        }
    }
}

#[test]
fn rs_at_least_noma_for_two_users() {
    let settings = SolverSettings::default();
    for seed in 0..5u64 {
        let h = rayleigh(2, 2, 200 + seed, 10.0);
        let noma = SlotProblem::new(Scheme::Noma, B, N0, P, h.clone(), vec![5e6; 2]);
        let a = solve_slot(&noma, &settings).unwrap();
        let b = solve_slot(&noma.with_scheme(Scheme::Rsma), &settings).unwrap();
        assert!(a.feasible && b.feasible);
        assert_eq!(a.decoding_order.as_ref().map(Vec::len), Some(2));
        assert!(
            b.multicast_bps >= a.multicast_bps * (1.0 - 1e-3),
            "seed {seed}: RS {} < NOMA {}",
            b.multicast_bps,
            a.multicast_bps
        );
    }
}

#[test]
fn aligned_channels_mulp_infeasible_rs_feasible() {
    // the feasibility story: parallel channels, 20 Mbit/s per follower
    let h = platoon(ChannelModel::Paper { mu: 2.0 }, 4);
    let mp = SlotProblem::new(Scheme::Mulp, B, N0, P, h, vec![2e7; 4]);
    let a = solve_slot(&mp, &SolverSettings::default()).unwrap();
    let rs = mp.with_scheme(Scheme::Rsma);
    let b = solve_slot(&rs, &SolverSettings::default()).unwrap();
    assert!(!a.feasible);
    assert!(b.feasible);
    check_consistent(&rs, &b);
    let split: f64 = b.common_split_bps.unwrap().iter().sum();
    assert!(
        split > 1e7,
        "RS must carry unicast in the common stream, split {split}"
    );
}

#[test]
fn monotone_in_demand_and_power() {
    let h = platoon(ChannelModel::UlaLos { mu: 2.0 }, 4);
    let s = SolverSettings::default();
    let mut prev = f64::INFINITY;
    for rth in [0.0, 5e6, 1e7, 2e7, 3e7] {
        let p = SlotProblem::new(Scheme::Rsma, B, N0, P, h.clone(), vec![rth; 4]);
        let c0 = solve_slot(&p, &s).unwrap().multicast_bps;
        assert!(
            c0 <= prev * (1.0 + 1e-4),
            "C0 increased with R^th: {c0} > {prev}"
        );
        prev = c0;
    }
    let mut prev = 0.0;
    for pw in [10.0, 20.0, 25.0, 30.0] {
        let p = SlotProblem::new(Scheme::Rsma, B, N0, pw, h.clone(), vec![5e6; 4]);
        let c0 = solve_slot(&p, &s).unwrap().multicast_bps;
        assert!(
            c0 >= prev * (1.0 - 1e-4),
            "C0 decreased with P: {c0} < {prev}"
        );
        prev = c0;
    }
}

#[test]
fn infeasible_demands_reported_infeasible() {
    let h = rayleigh(3, 4, 7, 10.0);
    for scheme in [Scheme::Rsma, Scheme::Mulp, Scheme::Noma] {
        let p0 = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![0.0; 3]);
        // above follower 0's single-user capacity: no scheme can meet it
        let too_much = capacity_bps(&p0, &h[0]) * 1.01;
        let p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![too_much, 1e6, 1e6]);
        let s = solve_slot(&p, &SolverSettings::default()).unwrap();
        assert!(!s.feasible, "{scheme:?}");
        assert!(s.precoders.is_none() && s.infeasible_reason.is_some());
        assert_eq!(s.multicast_bps, 0.0);
    }
}

#[test]
fn zero_csit_error_gives_perfect_csit_rates() {
    // eqs 6-9 written out independently here
    let h = rayleigh(3, 2, 9, 12.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut cn = || {
        C::new(
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        ) * 1e-1
    };
    let pre = rsma_downlink::Precoders {
        common: Some((0..2).map(|_| cn()).collect()),
        private: (0..3).map(|_| (0..2).map(|_| cn()).collect()).collect(),
    };
    let p = SlotProblem::new(Scheme::Rsma, B, N0, P, h.clone(), vec![0.0; 3]);
    let r = rates::evaluate(&p, &pre).unwrap();
    let s2 = p.noise_power_w();
    let dot = |a: &[C], b: &[C]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.conj() * y)
            .sum::<C>()
            .norm_sqr()
    };
    for k in 0..3 {
        let inter: f64 = pre.private.iter().map(|pi| dot(&h[k], pi)).sum();
        let gc = dot(&h[k], pre.common.as_ref().unwrap()) / (inter + s2);
        let gp = dot(&h[k], &pre.private[k]) / (inter - dot(&h[k], &pre.private[k]) + s2);
        assert!(
            rel(
                r.common_per_user_bps.as_ref().unwrap()[k],
                B * (1.0 + gc).log2()
            ) < 1e-12
        );
        assert!(rel(r.private_bps[k], B * (1.0 + gp).log2()) < 1e-12);
    }
    // any error strictly lowers the design rates of the same precoders
    let mut pe = p.clone();
    pe.csit_error = vec![0.1; 3];
    let re = rates::evaluate(&pe, &pre).unwrap();
    for k in 0..3 {
        assert!(re.private_bps[k] < r.private_bps[k]);
    }
}

#[test]
fn csit_error_caps_rates_whatever_the_snr() {
    let h = platoon(ChannelModel::UlaLos { mu: 2.0 }, 4);
    let s = SolverSettings::default();
    let c0 = |pw: f64, eps: f64| {
        let mut p = SlotProblem::new(Scheme::Rsma, B, N0, pw, h.clone(), vec![1e6; 4]);
        p.csit_error = vec![eps; 4];
        solve_slot(&p, &s).unwrap().multicast_bps
    };
    let gain_perfect = c0(45.0, 0.0) - c0(25.0, 0.0);
    let gain_err = c0(45.0, 0.1) - c0(25.0, 0.1);
    // 20 dB more power: ~6.6 bit/s/Hz more with perfect CSIT, almost nothing with eps = 0.1
    assert!(gain_perfect > 5.0 * B, "{gain_perfect}");
    assert!(
        gain_err < 0.05 * gain_perfect,
        "{gain_err} vs {gain_perfect}"
    );
}

#[test]
fn monte_carlo_no_outage_without_error_robust_design_beats_naive() {
    let h = platoon(ChannelModel::UlaLos { mu: 2.0 }, 4);
    let mut p = SlotProblem::new(Scheme::Rsma, B, N0, P, h, vec![2e6; 4]);
    let sol = solve_slot(&p, &SolverSettings::default()).unwrap();
    let pre = sol.precoders.unwrap();
    let mc = montecarlo::evaluate(&p, &pre, 200, 1).unwrap();
    assert_eq!(mc.outage_multicast, Some(0.0));
    assert!(rel(mc.ergodic_private_bps[0], sol.private_bps[0]) < 1e-9);
    // a design that ignores a real CSIT error (eps = 0.1) loses the common stream in many
    // samples; the design that treats the error as noise (eqs 11-12) keeps it far more often
    let naive = montecarlo::evaluate_against(&p, &pre, &[0.1; 4], 400, 2).unwrap();
    p.csit_error = vec![0.1; 4];
    let sol = solve_slot(&p, &SolverSettings::default()).unwrap();
    let robust = montecarlo::evaluate(&p, sol.precoders.as_ref().unwrap(), 400, 2).unwrap();
    let (on, or) = (
        naive.outage_multicast.unwrap(),
        robust.outage_multicast.unwrap(),
    );
    assert!(on > 0.2, "naive outage {on}");
    assert!(or < on, "robust {or} vs naive {on}");
}

#[test]
fn min_power_meets_demands_and_grows_with_them() {
    let h = platoon(ChannelModel::UlaLos { mu: 2.0 }, 4);
    let mut last = 0.0;
    for rth in [2e5, 5e5, 1e6] {
        let p = SlotProblem::new(Scheme::Rsma, B, N0, P, h.clone(), vec![rth; 4]);
        let m = solve_min_power(&p).unwrap();
        assert!(m.feasible);
        for r in &m.private_bps {
            assert!(*r >= rth * (1.0 - 1e-6));
        }
        assert!(m.power_w > last);
        last = m.power_w;
        assert!(m.power_w <= p.power_w());
    }
    // followers 0 and 3 share a lane, so their ULA channels are parallel: 2 bit/s/Hz each
    // needs gamma/(1+gamma) summing above 1, impossible at any power
    let p = SlotProblem::new(Scheme::Rsma, B, N0, P, h, vec![1e7; 4]);
    let m = solve_min_power(&p).unwrap();
    assert!(!m.feasible && m.power_w.is_infinite());
}

#[test]
fn decomposed_latency_equals_joint_solve() {
    let settings = SolverSettings::builder()
        .starts(2)
        .rs_from_mulp(false)
        .build();
    let fvs = [(-10.0, 0.0), (-25.0, 3.7), (-35.0, 0.0)];
    let slots: Vec<SlotProblem> = (0..3)
        .map(|t| {
            let f: Vec<(f64, f64)> = fvs.iter().map(|&(x, y)| (x - 4.0 * t as f64, y)).collect();
            let h = channels_from_positions(
                Pose {
                    x: 0.0,
                    y: 0.0,
                    heading: 0.0,
                },
                &f,
                3,
                ChannelModel::UlaLos { mu: 2.0 },
                1,
            )
            .unwrap();
            SlotProblem::new(Scheme::Mulp, B, N0, P, h, vec![3e6; 3])
        })
        .collect();
    let dt = 0.05;
    // choose B0 so that delivery falls in the middle of slot 2 (away from a tie)
    let probe = solve_latency_with(
        &slots,
        1e30,
        dt,
        &settings,
        &LatencyOptions {
            warm_cold_starts: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let c: Vec<f64> = probe.slots.iter().map(|s| s.multicast_bps * dt).collect();
    assert!(probe.latency_slots.is_none());
    let cold: Vec<f64> = slots
        .iter()
        .map(|p| solve_slot(p, &settings).unwrap().multicast_bps * dt)
        .collect();
    for (n, b0) in [
        (1usize, 0.5 * c[0]),
        (2, c[0] + 0.5 * c[1]),
        (3, c[0] + c[1] + 0.5 * c[2]),
    ] {
        let dec = solve_latency_with(
            &slots,
            b0,
            dt,
            &settings,
            &LatencyOptions {
                warm_cold_starts: 2,
                ..Default::default()
            },
        )
        .unwrap();
        let (joint, bits) = solve_joint_bruteforce(&slots, b0, dt, &settings).unwrap();
        assert_eq!(dec.latency_slots, Some(n));
        assert_eq!(joint, Some(n));
        // the joint solve from the same cold starts delivers what the per-slot solves do
        let prefix: f64 = cold[..n].iter().sum();
        assert!(
            rel(bits[n - 1], prefix) < 1e-3,
            "joint {} vs decomposed {prefix}",
            bits[n - 1]
        );
    }
    // never delivered within T
    let dec = solve_latency_with(
        &slots,
        10.0 * c.iter().sum::<f64>(),
        dt,
        &settings,
        &LatencyOptions::default(),
    )
    .unwrap();
    assert_eq!(dec.latency_slots, None);
}

#[test]
fn results_do_not_depend_on_threads() {
    let h = platoon(
        ChannelModel::Rician {
            mu: 2.0,
            k_factor: 3.0,
        },
        4,
    );
    for scheme in [Scheme::Rsma, Scheme::Noma] {
        let p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![2e6; 4]);
        let a = solve_slot(&p, &SolverSettings::builder().threads(1).build()).unwrap();
        let b = solve_slot(&p, &SolverSettings::builder().threads(2).build()).unwrap();
        assert_eq!(a.multicast_bps, b.multicast_bps);
        assert_eq!(a.precoders, b.precoders);
    }
}

/// The log-form (second-order cone) rate constraint and the exponential cone of eqs 24a/26b
/// are two ways of solving the same slot: the C0 they reach agrees to 0.1%.
#[test]
fn second_order_rate_cone_agrees_with_exponential_cone() {
    use rsma_downlink::RateCone;
    for seed in 0..3 {
        let h = rayleigh(3, 4, 100 + seed, 12.0);
        for scheme in [Scheme::Rsma, Scheme::Mulp, Scheme::Noma] {
            let mut p = SlotProblem::new(scheme, B, N0, P, h.clone(), vec![2e6; 3]);
            p.csit_error = vec![0.02; 3];
            let exp = solve_slot(
                &p,
                &SolverSettings::builder()
                    .rate_cone(RateCone::Exponential)
                    .build(),
            )
            .unwrap();
            let soc = solve_slot(
                &p,
                &SolverSettings::builder()
                    .rate_cone(RateCone::SecondOrder)
                    .build(),
            )
            .unwrap();
            assert!(exp.feasible && soc.feasible, "{scheme:?} seed {seed}");
            check_consistent(&p, &soc);
            assert!(
                rel(soc.multicast_bps, exp.multicast_bps) < 1e-3,
                "{scheme:?} seed {seed}: soc {} exp {}",
                soc.multicast_bps,
                exp.multicast_bps
            );
        }
    }
}

/// The demand-aware start gives each private stream exactly the SINR its demand needs (eq 7
/// with the eq-11 error term, evaluated from scratch by `rates::evaluate`).
#[test]
fn least_private_powers_meet_demands_exactly() {
    use rsma_downlink::starts::least_private_powers;
    let h = rayleigh(4, 4, 7, 10.0);
    let mut p = SlotProblem::new(Scheme::Mulp, B, N0, P, h.clone(), vec![4e6, 1e6, 2e6, 3e6]);
    p.csit_error = vec![0.01, 0.02, 0.0, 0.03];
    let np = p.normalize().unwrap();
    // MRT directions: interference between the privates is not zero
    let dirs: Vec<Vec<C>> =
        np.g.iter()
            .map(|g| {
                let n = g.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
                g.iter().map(|c| c / n).collect()
            })
            .collect();
    let pw = least_private_powers(&np, &dirs).expect("a small demand is reachable");
    let scale = p.power_w().sqrt();
    let pre = rsma_downlink::Precoders {
        common: Some(vec![C::new(0.0, 0.0); 4]),
        private: dirs
            .iter()
            .zip(&pw)
            .map(|(d, x)| d.iter().map(|c| c * (x.sqrt() * scale)).collect())
            .collect(),
    };
    let r = rates::evaluate(&p, &pre).unwrap();
    for (u, &rp) in r.private_bps.iter().enumerate() {
        assert!(
            rel(rp, p.unicast_min_bps[u]) < 1e-5,
            "user {u}: {rp} vs {}",
            p.unicast_min_bps[u]
        );
    }
}

#[test]
fn q_h_penalty_trades_private_power_for_c0() {
    // (20a) as a per-slot option: C0 - Q_h sum_k Gamma-hat_k / sigma^2 (docs/model/downlink.md).
    // NOMA, whose every stream carries the model, uses the whole budget without the penalty;
    // (RS and MU-LP already give their privates little more than the demand-meeting power.)
    let h = rayleigh(3, 4, 11, 10.0);
    let mut p = SlotProblem::new(Scheme::Noma, B, N0, P, h, vec![1e6; 3]);
    p.csit_error = vec![0.05; 3];
    let private_w = |s: &rsma_downlink::SlotSolution| -> f64 {
        let pre = s.precoders.as_ref().expect("feasible");
        pre.private
            .iter()
            .map(|v| v.iter().map(|c| c.norm_sqr()).sum::<f64>())
            .sum()
    };
    let plain = solve_slot(&p, &SolverSettings::default()).unwrap();
    assert!(plain.feasible);
    assert_eq!(plain.penalty, 0.0);
    let q_h = 1e-5;
    let s = SolverSettings::builder().q_h(q_h).build();
    let pen = solve_slot(&p, &s).unwrap();
    assert!(pen.feasible);
    check_consistent(&p, &pen);
    // the reported penalty is eq 11's Gamma-hat over the noise power, recomputed here
    let pre = pen.precoders.as_ref().unwrap();
    let want: f64 = (0..3)
        .map(|k| {
            let pk: f64 = pre.private[k].iter().map(|c| c.norm_sqr()).sum();
            let hk: f64 = p.channels[k].iter().map(|c| c.norm_sqr()).sum();
            q_h * 0.05f64.powi(2) * pk * hk / p.noise_power_w()
        })
        .sum();
    assert!(rel(pen.penalty, want) < 1e-9, "{} vs {want}", pen.penalty);
    assert!(
        pen.penalty > 1e-2,
        "the test weight must matter: {}",
        pen.penalty
    );
    // the penalty leaves power unused and costs multicast rate
    assert!(private_w(&plain) > 0.99 * p.power_w());
    assert!(private_w(&pen) < 0.9 * private_w(&plain));
    assert!(pen.multicast_bps <= plain.multicast_bps * (1.0 + 1e-6));
}

#[test]
fn extrapolation_shortens_slow_tails_without_losing_c0() {
    // The paper model at 10 Mbit/s: MU-LP infeasible, RS crawls along a slow linear tail.
    let h = platoon(ChannelModel::Paper { mu: 2.0 }, 4);
    let mut p = SlotProblem::new(Scheme::Rsma, B, N0, P, h, vec![1e7; 4]);
    p.csit_error = vec![0.02; 4];
    let off = solve_slot(&p, &SolverSettings::builder().extrapolation(false).build()).unwrap();
    let on = solve_slot(&p, &SolverSettings::default()).unwrap();
    assert!(off.feasible && on.feasible);
    check_consistent(&p, &on);
    assert!(
        on.multicast_bps >= off.multicast_bps * (1.0 - 1e-5),
        "{} vs {}",
        on.multicast_bps,
        off.multicast_bps
    );
    assert!(
        on.total_iterations < off.total_iterations,
        "{} vs {} SCA iterations",
        on.total_iterations,
        off.total_iterations
    );
    // every logged objective of the winning run still rises (monotone SCA)
    for w in on
        .log
        .windows(2)
        .filter(|w| w[0].phase == 2 && w[1].phase == 2)
    {
        assert!(w[1].value >= w[0].value - 1e-9 * w[0].value.abs().max(1.0));
    }
}
