//! `rsma-iov reproduce`: every result of the paper's Case Studies, as PNG + SVG with the CSV it
//! was drawn from, and `report.md` putting our numbers next to the paper's claims.
//!
//! The work is split into units (the three coupled cases S1, S2, S1-rain; the FEEL training;
//! the points of the Fig 6 sweeps). Each finished unit is stored at once under
//! `OUT/.units/`, so an interrupted reproduction resumes without redoing finished units.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use rsma_plot::{LineChart, Mark, Series};
use serde::{Deserialize, Serialize};

use crate::bcd::BcdIterate;
use crate::config::{Config, CsitMode, ScenarioName, SchemeName, Weather};
use crate::feel::{self, FeelCurves, RoundMetrics};
use crate::output::{self, write_file};
use crate::run::{self, CoupledRun, RunProgress};
use crate::store::Store;

/// What a reproduction keeps of one coupled case (enough for the report and the tables).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseDigest {
    pub name: String,
    pub title: String,
    pub schemes: BTreeMap<SchemeName, SchemeDigest>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SchemeDigest {
    pub latency_s: Option<f64>,
    pub objective: Option<f64>,
    pub bcd: Vec<BcdIterate>,
    /// (mean, var) of heading, velocity, acceleration, steering (Tables III/IV).
    pub motion: [(f64, f64); 4],
    pub min_vehicle_distance_m: f64,
    pub task_completed: bool,
    pub failed_nmpc_steps: usize,
    pub infeasible_slots: usize,
    pub wall_seconds: f64,
    /// Mean multicast rate of the slots before delivery (bit/s).
    pub mean_multicast_bps: Option<f64>,
    /// Mean sum rate before and after delivery (bit/s).
    pub mean_sum_rate_before_bps: Option<f64>,
    pub mean_sum_rate_after_bps: Option<f64>,
    /// SCA objective per iteration in slot 0 (phase, value in bit/s/Hz) (Fig 10).
    pub sca_log: Vec<(u8, f64)>,
    /// NMPC objective per solver iteration in step 0 (Fig 11).
    pub mpc_log: Vec<f64>,
    pub nmpc_solve_ms_median: f64,
    pub nmpc_solve_ms_max: f64,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v
        .filter(|x| x.is_finite())
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

pub fn digest(name: &str, title: &str, run: &CoupledRun) -> CaseDigest {
    let schemes = run
        .schemes
        .iter()
        .map(|s| {
            let m = &s.platoon.evaluation.motion;
            let n = s.plan.latency.latency_slots.unwrap_or(0);
            let rates = &s.plan.sum_rate_bps;
            let sol0 = s
                .plan
                .latency
                .slots
                .first()
                .and_then(|o| o.solution.as_ref());
            let d = SchemeDigest {
                latency_s: s.plan.latency.latency_s,
                objective: s.objective.is_finite().then_some(s.objective),
                bcd: s.log.clone(),
                motion: [
                    (m.heading.mean, m.heading.variance),
                    (m.velocity.mean, m.velocity.variance),
                    (m.acceleration.mean, m.acceleration.variance),
                    (m.steering.mean, m.steering.variance),
                ],
                min_vehicle_distance_m: s.platoon.evaluation.min_vehicle_distance_m,
                task_completed: s.platoon.evaluation.task.completed,
                failed_nmpc_steps: s.platoon.failed_steps,
                infeasible_slots: s.plan.infeasible_slots,
                wall_seconds: s.wall_seconds,
                mean_multicast_bps: mean(
                    s.plan.latency.slots[..n.min(rates.len())]
                        .iter()
                        .map(|o| o.multicast_bps),
                ),
                mean_sum_rate_before_bps: mean(rates[..n.min(rates.len())].iter().copied()),
                mean_sum_rate_after_bps: mean(rates[n.min(rates.len())..].iter().copied()),
                sca_log: sol0.map_or(vec![], |x| {
                    x.log.iter().map(|l| (l.phase, l.value)).collect()
                }),
                mpc_log: s
                    .platoon
                    .steps
                    .first()
                    .map_or(vec![], |st| st.objective_per_iteration.clone()),
                nmpc_solve_ms_median: s.platoon.evaluation.solve_ms.median,
                nmpc_solve_ms_max: s.platoon.evaluation.solve_ms.max,
            };
            (s.scheme, d)
        })
        .collect();
    CaseDigest {
        name: name.into(),
        title: title.into(),
        schemes,
    }
}

/// A Fig 6 point: downlink latency on the stand-alone S1 trajectory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LatencyPoint {
    pub vehicles: usize,
    pub power_dbm: f64,
    pub csit: String,
    pub scheme: SchemeName,
    pub latency_s: Option<f64>,
    pub infeasible_slots: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    #[error("{unit}: {message}")]
    Unit { unit: String, message: String },
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    Output(#[from] output::OutputError),
    #[error(transparent)]
    Plot(#[from] rsma_plot::PlotError),
}

fn unit_err(unit: &str) -> impl Fn(String) -> ReproduceError + '_ {
    move |message| ReproduceError::Unit {
        unit: unit.to_string(),
        message,
    }
}

/// The sizes of a reproduction.
#[derive(Debug, Clone)]
pub struct Plan {
    pub quick: bool,
    pub feel_rounds: usize,
    pub feel_eval_every: usize,
    pub sizes: Vec<usize>,
    pub powers_dbm: Vec<f64>,
    pub bcd_iterations: usize,
}

impl Plan {
    pub fn new(quick: bool) -> Plan {
        if quick {
            Plan {
                quick,
                feel_rounds: 40,
                feel_eval_every: 10,
                sizes: vec![2, 4, 6, 8],
                powers_dbm: vec![15.0, 25.0, 35.0],
                bcd_iterations: 3,
            }
        } else {
            Plan {
                quick,
                feel_rounds: 400,
                feel_eval_every: 20,
                sizes: (2..=10).collect(),
                powers_dbm: vec![10.0, 15.0, 20.0, 25.0, 30.0, 35.0],
                bcd_iterations: 5,
            }
        }
    }
}

fn base_config(plan: &Plan) -> Config {
    let mut c = Config::default();
    c.bcd.max_iterations = plan.bcd_iterations;
    c.feel.enabled = false;
    c
}

/// Runs (or resumes) the whole reproduction into `out`; returns the path of `report.md`.
pub fn reproduce(
    out: &Path,
    quick: bool,
    feel_data: Option<&Path>,
    progress: &dyn RunProgress,
) -> Result<PathBuf, ReproduceError> {
    let plan = Plan::new(quick);
    let store = Store::open(out.join(".units"))?;
    let base = base_config(&plan);
    let model_bits = crate::model_bits(&base);

    // Figs 3 / 7 / 8, Tables III / IV, Figs 5 and 9-11: the three coupled cases.
    let cases: [(&str, &str, ScenarioName, Weather); 3] = [
        (
            "fig3_s1",
            "S1 (obstacle), dry road",
            ScenarioName::S1,
            Weather::Dry,
        ),
        (
            "fig7_s2",
            "S2 (crossroad), dry road",
            ScenarioName::S2,
            Weather::Dry,
        ),
        (
            "fig8_s1_rain",
            "S1 (obstacle), rainy road",
            ScenarioName::S1,
            Weather::Rain,
        ),
    ];
    let mut digests = BTreeMap::new();
    for (name, title, scenario, weather) in cases {
        if let Some(d) = store.get::<CaseDigest>(name)? {
            progress.message(&format!("{name}: done earlier, skipped"));
            digests.insert(name.to_string(), d);
            continue;
        }
        progress.message(&format!("{name}: coupled run ({title})"));
        let mut c = base.clone();
        c.scenario.name = scenario;
        c.scenario.weather = weather;
        // schemes one after another, so that Fig 5 compares their times on a whole machine
        let r = run::run_coupled_with(&c, model_bits, progress, false)
            .map_err(|e| unit_err(name)(e.to_string()))?;
        output::write_run(&r, None, &out.join(name))?;
        let d = digest(name, title, &r);
        store.put(name, &d)?;
        digests.insert(name.to_string(), d);
    }

    // Fig 4: FEEL accuracy and loss against time, on the S1 latencies.
    let feel_curves = match feel_data {
        None => None,
        Some(dir) => {
            let s1 = &digests["fig3_s1"];
            let rounds: Vec<RoundMetrics> = match store.get::<Vec<RoundMetrics>>("feel")? {
                Some(r) => r,
                None => {
                    progress.message(&format!(
                        "fig4: federated training, {} rounds",
                        plan.feel_rounds
                    ));
                    let mut c = base.clone();
                    c.feel.enabled = true;
                    c.feel.rounds = plan.feel_rounds;
                    c.feel.data = dir.to_string_lossy().into_owned();
                    let r = feel::train(
                        &c,
                        &out.join("fig4_feel").join("training"),
                        plan.feel_eval_every,
                        |n, total, acc| {
                            if n % plan.feel_eval_every == 0 {
                                progress.message(&format!(
                                    "fig4: round {n}/{total}{}",
                                    acc.map_or(String::new(), |a| format!(
                                        ", test accuracy {:.2}%",
                                        100.0 * a
                                    ))
                                ));
                            }
                        },
                    )
                    .map_err(unit_err("fig4"))?;
                    store.put("feel", &r)?;
                    r
                }
            };
            let mut round_time_s = BTreeMap::new();
            let mut downlink_latency_s = BTreeMap::new();
            for (scheme, d) in &s1.schemes {
                round_time_s.insert(
                    *scheme,
                    feel::round_time(d.latency_s, base.feel.local_compute_s, base.feel.uplink_s),
                );
                downlink_latency_s.insert(*scheme, d.latency_s);
            }
            let curves = FeelCurves {
                rounds,
                round_time_s,
                downlink_latency_s,
            };
            write_file(&out.join("fig4_feel").join("feel.csv"), curves.csv())?;
            curves.figures(&out.join("fig4_feel"))?;
            Some(curves)
        }
    };

    // Fig 6: latency against platoon size and transmit power, perfect and imperfect CSIT.
    let points = latency_sweep(&plan, &base, model_bits, &store, progress)?;
    write_fig6(&points, &plan, out)?;
    write_fig5(&digests, out)?;
    // Fig 11 needs the objective per solver iteration, which only the IPOPT backend reports:
    // one NMPC step of S1 solved by IPOPT (the closed loops above use OpEn).
    let mpc_log: Vec<f64> = match store.get::<Vec<f64>>("fig11_mpc")? {
        Some(v) => v,
        None => {
            let (scenario, _) =
                run::platoon_setup(&base).map_err(|e| unit_err("fig11")(e.to_string()))?;
            let settings = rsma_platoon::Settings::builder()
                .backend(rsma_platoon::Backend::Ipopt)
                .reproducible()
                .build()
                .map_err(|e| unit_err("fig11")(e.to_string()))?;
            let r = rsma_platoon::simulate(&scenario.with_steps(1), &settings, None)
                .map_err(|e| unit_err("fig11")(e.to_string()))?;
            let v = r
                .steps
                .first()
                .map_or(vec![], |s| s.objective_per_iteration.clone());
            store.put("fig11_mpc", &v)?;
            v
        }
    };
    let mut s1 = digests["fig3_s1"].clone();
    for d in s1.schemes.values_mut() {
        if d.mpc_log.is_empty() {
            d.mpc_log = mpc_log.clone();
        }
    }
    write_convergence(&s1, out)?;
    let mut digests = digests;
    digests.insert("fig3_s1".into(), s1);
    let report = report(&plan, &digests, feel_curves.as_ref(), &points, model_bits);
    Ok(write_file(&out.join("report.md"), report)?)
}

const CSIT_MODES: [(&str, CsitMode, f64); 3] = [
    ("perfect", CsitMode::Perfect, 0.0),
    ("motion", CsitMode::Motion, 0.0),
    ("fixed-0.05", CsitMode::Fixed, 0.05),
];

fn latency_sweep(
    plan: &Plan,
    base: &Config,
    model_bits: f64,
    store: &Store,
    progress: &dyn RunProgress,
) -> Result<Vec<LatencyPoint>, ReproduceError> {
    // Grid: (vehicles, power) pairs of the two one-dimensional sweeps, each for every CSIT
    // mode and scheme; the stand-alone trajectory of each platoon size is simulated once.
    let mut pairs: Vec<(usize, f64)> = plan
        .sizes
        .iter()
        .map(|&k| (k, base.downlink.power_dbm))
        .collect();
    for &p in &plan.powers_dbm {
        if !pairs.contains(&(base.scenario.vehicles, p)) {
            pairs.push((base.scenario.vehicles, p));
        }
    }
    let mut sizes: Vec<usize> = pairs.iter().map(|p| p.0).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut out = Vec::new();
    for k in sizes {
        let key = |p: f64, csit: &str, s: SchemeName| format!("fig6-k{k}-p{p}-{csit}-{s}");
        let todo: Vec<(f64, &str, CsitMode, f64, SchemeName)> = pairs
            .iter()
            .filter(|pr| pr.0 == k)
            .flat_map(|&(_, p)| {
                CSIT_MODES.iter().flat_map(move |&(name, mode, eps)| {
                    SchemeName::ALL
                        .into_iter()
                        .map(move |s| (p, name, mode, eps, s))
                })
            })
            .collect();
        let mut missing = Vec::new();
        for t in &todo {
            match store.get::<LatencyPoint>(&key(t.0, t.1, t.4))? {
                Some(p) => out.push(p),
                None => missing.push(*t),
            }
        }
        if missing.is_empty() {
            continue;
        }
        progress.message(&format!(
            "fig6: platoon of {k} vehicles, {} downlink points",
            missing.len()
        ));
        let mut c = base.clone();
        c.scenario.vehicles = k;
        let (scenario, settings) =
            run::platoon_setup(&c).map_err(|e| unit_err("fig6")(e.to_string()))?;
        let stage = run::PlatoonStage {
            scenario: scenario.clone(),
            settings,
            standalone: None,
        };
        let (_, pv) = stage
            .simulate(None)
            .map_err(|e| unit_err("fig6")(e.to_string()))?;
        let results: Vec<Result<LatencyPoint, ReproduceError>> = missing
            .par_iter()
            .map(|&(p, name, mode, eps, scheme)| {
                let mut c = c.clone();
                c.downlink.power_dbm = p;
                c.downlink.csit = mode;
                c.downlink.csit_error = eps;
                let mut stage = run::DownlinkStage::new(&c, scheme, model_bits, &scenario);
                let (plan, _) = crate::bcd::DownlinkBlock::solve(&mut stage, &pv.trajectory)
                    .map_err(|e| unit_err("fig6")(e.to_string()))?;
                let point = LatencyPoint {
                    vehicles: k,
                    power_dbm: p,
                    csit: name.to_string(),
                    scheme,
                    latency_s: plan.latency.latency_s,
                    infeasible_slots: plan.infeasible_slots,
                };
                store.put(&key(p, name, scheme), &point)?;
                Ok(point)
            })
            .collect();
        for r in results {
            out.push(r?);
        }
    }
    Ok(out)
}

fn write_fig6(points: &[LatencyPoint], plan: &Plan, out: &Path) -> Result<(), ReproduceError> {
    let dir = out.join("fig6_latency");
    let mut csv =
        String::from("vehicles,followers,power_dbm,csit,scheme,latency_s,infeasible_slots\n");
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| {
        (a.csit.as_str(), a.scheme, a.vehicles)
            .cmp(&(b.csit.as_str(), b.scheme, b.vehicles))
            .then(a.power_dbm.total_cmp(&b.power_dbm))
    });
    for p in &sorted {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{}",
            p.vehicles,
            p.vehicles - 1,
            p.power_dbm,
            p.csit,
            p.scheme,
            p.latency_s.map_or(String::new(), |l| l.to_string()),
            p.infeasible_slots
        );
    }
    write_file(&dir.join("fig6.csv"), csv)?;
    let base = Config::default();
    for (csit, _, _) in CSIT_MODES {
        let mut by_k = LineChart::new(
            format!("FEEL downlink latency vs platoon size ({csit} CSIT)"),
            "followers K",
            "latency [s]",
        );
        let mut by_p = LineChart::new(
            format!("FEEL downlink latency vs transmit power ({csit} CSIT)"),
            "P [dBm]",
            "latency [s]",
        );
        for s in SchemeName::ALL {
            let k_pts: Vec<(f64, f64)> = plan
                .sizes
                .iter()
                .filter_map(|&k| {
                    sorted
                        .iter()
                        .find(|p| {
                            p.csit == csit
                                && p.scheme == s
                                && p.vehicles == k
                                && p.power_dbm == base.downlink.power_dbm
                        })
                        .and_then(|p| Some(((k - 1) as f64, p.latency_s?)))
                })
                .collect();
            let p_pts: Vec<(f64, f64)> = plan
                .powers_dbm
                .iter()
                .filter_map(|&pw| {
                    sorted
                        .iter()
                        .find(|p| {
                            p.csit == csit
                                && p.scheme == s
                                && p.vehicles == base.scenario.vehicles
                                && p.power_dbm == pw
                        })
                        .and_then(|p| Some((pw, p.latency_s?)))
                })
                .collect();
            by_k = by_k.series(Series::new(s.label(), k_pts).mark(Mark::LinePoints));
            by_p = by_p.series(Series::new(s.label(), p_pts).mark(Mark::LinePoints));
        }
        by_k.save(&dir.join(format!("latency_vs_size_{csit}")))?;
        by_p.save(&dir.join(format!("latency_vs_power_{csit}")))?;
    }
    Ok(())
}

fn write_fig5(digests: &BTreeMap<String, CaseDigest>, out: &Path) -> Result<(), ReproduceError> {
    let dir = out.join("fig5_execution_time");
    let mut csv = String::from("case,scheme,wall_seconds,bcd_iterations\n");
    let mut chart = LineChart::new(
        "Execution time of the BCD per scheme",
        "scheme (1 = RSMA, 2 = MU-LP, 3 = NOMA)",
        "wall time [s]",
    );
    for d in digests.values() {
        let mut pts = Vec::new();
        for (i, s) in SchemeName::ALL.iter().enumerate() {
            if let Some(x) = d.schemes.get(s) {
                let _ = writeln!(
                    csv,
                    "{},{},{},{}",
                    d.name,
                    s,
                    x.wall_seconds,
                    x.bcd.len() - 1
                );
                pts.push(((i + 1) as f64, x.wall_seconds));
            }
        }
        chart = chart.series(Series::new(d.title.clone(), pts).mark(Mark::LinePoints));
    }
    write_file(&dir.join("fig5.csv"), csv)?;
    chart.save(&dir.join("execution_time"))?;
    Ok(())
}

fn write_convergence(d: &CaseDigest, out: &Path) -> Result<(), ReproduceError> {
    let dir = out.join("fig9_11_convergence");
    let mut bcd = LineChart::new(
        "Fig 9a: BCD objective (19a), S1",
        "BCD iteration",
        "objective",
    );
    let mut bgap = LineChart::new(
        "Fig 9b: BCD convergence gap, S1",
        "BCD iteration",
        "|F_n - F_(n-1)|",
    )
    .log_y(true);
    let mut sca = LineChart::new(
        "Fig 10a: SCA objective, slot 0, S1",
        "SCA iteration",
        "C0 [bit/s/Hz] (phase 2)",
    );
    let mut sgap = LineChart::new(
        "Fig 10b: SCA convergence gap",
        "SCA iteration",
        "|obj_n - obj_(n-1)|",
    )
    .log_y(true);
    let mut mpc = LineChart::new(
        "Fig 11a: NMPC objective (31), step 0, S1",
        "solver iteration",
        "objective",
    );
    let mut mgap = LineChart::new(
        "Fig 11b: NMPC convergence gap",
        "solver iteration",
        "|obj_n - obj_(n-1)|",
    )
    .log_y(true);
    let mut csv = String::from("figure,scheme,iteration,value\n");
    for (s, x) in &d.schemes {
        let acc: Vec<(f64, f64)> = x
            .bcd
            .iter()
            .filter(|i| i.accepted)
            .map(|i| (i.iteration as f64, i.objective))
            .collect();
        bcd = bcd.series(Series::new(s.label(), acc.clone()).mark(Mark::LinePoints));
        bgap = bgap.series(Series::new(s.label(), gaps(&acc)).mark(Mark::LinePoints));
        let obj: Vec<(f64, f64)> = x
            .sca_log
            .iter()
            .enumerate()
            .filter(|(_, l)| l.0 == 2)
            .map(|(i, l)| ((i + 1) as f64, l.1))
            .collect();
        sca = sca.series(Series::new(s.label(), obj.clone()).mark(Mark::LinePoints));
        sgap = sgap.series(Series::new(s.label(), gaps(&obj)).mark(Mark::LinePoints));
        let m: Vec<(f64, f64)> = x
            .mpc_log
            .iter()
            .enumerate()
            .map(|(i, v)| ((i + 1) as f64, *v))
            .collect();
        mpc = mpc.series(Series::new(s.label(), m.clone()));
        mgap = mgap.series(Series::new(s.label(), gaps(&m)));
        for (fig, pts) in [("9", &acc), ("10", &obj), ("11", &m)] {
            for (i, v) in pts {
                let _ = writeln!(csv, "{fig},{s},{i},{v}");
            }
        }
    }
    write_file(&dir.join("convergence.csv"), csv)?;
    for (chart, stem) in [
        (bcd, "fig9a_bcd_objective"),
        (bgap, "fig9b_bcd_gap"),
        (sca, "fig10a_sca_objective"),
        (sgap, "fig10b_sca_gap"),
        (mpc, "fig11a_mpc_objective"),
        (mgap, "fig11b_mpc_gap"),
    ] {
        match chart.save(&dir.join(stem)) {
            Ok(_) | Err(rsma_plot::PlotError::Empty { .. }) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

fn gaps(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    pts.windows(2)
        .map(|w| (w[1].0, (w[1].1 - w[0].1).abs()))
        .collect()
}

fn f(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn verdict(ok: Option<bool>) -> &'static str {
    match ok {
        Some(true) => "**holds**",
        Some(false) => "**does not hold**",
        None => "**cannot be checked**",
    }
}

/// The markdown report: each result in the paper's order, next to what the paper claims.
fn report(
    plan: &Plan,
    digests: &BTreeMap<String, CaseDigest>,
    feel: Option<&FeelCurves>,
    points: &[LatencyPoint],
    model_bits: f64,
) -> String {
    let mut r = String::new();
    let c = Config::default();
    let _ = writeln!(r, "# Reproduction of the paper's case studies\n");
    let _ = writeln!(
        r,
        "Generated by `rsma-iov reproduce{}`. Every number below was measured by this run; where it \
         disagrees with the paper the report says so. Setup: 1 LV + {} FVs, M = {}, P = {} dBm, B = {} MHz, \
         N0 = {} dBm/Hz, channel model `{:?}`, unicast demand {} Mbit/s per follower, B0 = {:.2} Mbit \
         (the FedAvg CNN), T = {} slots of 50 ms, BCD N_c = {}. Modelling choices: docs/MODEL.md.\n",
        if plan.quick { " --quick" } else { "" },
        c.followers(),
        c.downlink.antennas,
        c.downlink.power_dbm,
        c.downlink.bandwidth_hz / 1e6,
        c.downlink.noise_psd_dbm_hz,
        c.downlink.channel,
        c.downlink.unicast_min_bps / 1e6,
        model_bits / 1e6,
        c.scenario.steps,
        plan.bcd_iterations
    );
    let names = [
        ("fig3_s1", "Fig 3"),
        ("fig7_s2", "Fig 7"),
        ("fig8_s1_rain", "Fig 8"),
    ];
    for (name, fig) in names {
        let Some(d) = digests.get(name) else { continue };
        let _ = writeln!(
            r,
            "## {fig}: vehicles' states and actions, sum rate ({})\n",
            d.title
        );
        let _ = writeln!(r, "![trajectories]({name}/motion_rsma/trajectories.png)\n");
        let _ = writeln!(
            r,
            "Heading, velocity, acceleration and steering: `{name}/motion_rsma/{{heading,velocity,acceleration,steering}}.png`; \
             sum rate: `{name}/sum_rate.png` (data: `{name}/sum_rate.csv`, trajectories `{name}/trajectory_*.csv`).\n"
        );
        let _ = writeln!(r, "![sum rate]({name}/sum_rate.png)\n");
        let _ = writeln!(r, "| scheme | FEEL latency [s] | mean C0 before delivery [Mbit/s] | mean sum rate before / after [Mbit/s] | min vehicle distance [m] | task completed | failed NMPC steps | infeasible slots |");
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
        for (s, x) in &d.schemes {
            let _ = writeln!(
                r,
                "| {} | {} | {} | {} / {} | {:.2} | {} | {} | {} |",
                s.label(),
                f(x.latency_s, 2),
                f(x.mean_multicast_bps.map(|v| v / 1e6), 2),
                f(x.mean_sum_rate_before_bps.map(|v| v / 1e6), 2),
                f(x.mean_sum_rate_after_bps.map(|v| v / 1e6), 2),
                x.min_vehicle_distance_m,
                x.task_completed,
                x.failed_nmpc_steps,
                x.infeasible_slots
            );
        }
        let get = |s: SchemeName| d.schemes.get(&s);
        let before = |s| get(s).and_then(|x| x.mean_sum_rate_before_bps);
        let claim = match (
            before(SchemeName::Rsma),
            before(SchemeName::Mulp),
            before(SchemeName::Noma),
        ) {
            (Some(a), Some(b), Some(n)) => Some(a >= b && a >= n && n <= b),
            _ => None,
        };
        let _ = writeln!(
            r,
            "\nPaper: RSMA has the highest sum rate while the model is sent, NOMA the lowest; after delivery all \
             schemes carry only the unicast demands and have the same sum rate. Ours: the ordering RSMA >= MU-LP >= NOMA \
             before delivery {}; after delivery every scheme sends exactly the demands at minimum power (same sum rate by construction).\n",
            verdict(claim)
        );
    }

    // Tables III and IV.
    for (name, table, paper) in [
        (
            "fig3_s1",
            "Table III (S1)",
            [
                [-0.0393, 14.2120, -0.2881, 0.0003],
                [0.0061, 0.1843, 0.0036, 0.0025],
            ],
        ),
        (
            "fig7_s2",
            "Table IV (S2)",
            [
                [0.0126, 14.2191, -0.2865, 0.0001],
                [0.0068, 0.1823, 0.0033, 0.0040],
            ],
        ),
    ] {
        let Some(d) = digests.get(name) else { continue };
        let _ = writeln!(
            r,
            "## {table}: mean and variance of the motion states, Upsilon of eq 32\n"
        );
        let _ = writeln!(
            r,
            "| scheme | row | heading | velocity | acceleration | steering |"
        );
        let _ = writeln!(r, "|---|---|---|---|---|---|");
        let _ = writeln!(
            r,
            "| paper, RSMA | mean | {} | {} | {} | {} |",
            paper[0][0], paper[0][1], paper[0][2], paper[0][3]
        );
        let _ = writeln!(
            r,
            "| paper, RSMA | variance | {} | {} | {} | {} |",
            paper[1][0], paper[1][1], paper[1][2], paper[1][3]
        );
        let rs = d.schemes.get(&SchemeName::Rsma);
        for (s, x) in &d.schemes {
            let m = x.motion;
            let _ = writeln!(
                r,
                "| {} | mean | {:.4} | {:.4} | {:.4} | {:.4} |",
                s.label(),
                m[0].0,
                m[1].0,
                m[2].0,
                m[3].0
            );
            let _ = writeln!(
                r,
                "| {} | variance | {:.4} | {:.4} | {:.4} | {:.4} |",
                s.label(),
                m[0].1,
                m[1].1,
                m[2].1,
                m[3].1
            );
            if let (Some(rs), true) = (rs, *s != SchemeName::Rsma) {
                let u: Vec<String> = (0..4)
                    .map(|i| {
                        format!(
                            "{:.4}",
                            rsma_platoon::stats::upsilon(m[i].1, rs.motion[i].1)
                        )
                    })
                    .collect();
                let _ = writeln!(r, "| {} | Upsilon | {} |", s.label(), u.join(" | "));
            }
        }
        let _ = writeln!(
            r,
            "\nThe paper's motion statistics are reproduced in kind, not in digits: our trajectories come from our \
             scenario specification (shared/spec/platoon-scenarios.md), not the authors' code. The paper finds the \
             variances of the three schemes equal to 3-4 decimals (Upsilon < 0.05); our Upsilon above is what the \
             coupling (the communication term of eq 31) changes between schemes.\n"
        );
    }

    // Fig 4.
    let _ = writeln!(r, "## Fig 4: FEEL accuracy and loss against time (S1)\n");
    match feel {
        Some(fc) => {
            let _ = writeln!(
                r,
                "![accuracy](fig4_feel/feel_accuracy.png)\n\n![loss](fig4_feel/feel_loss.png)\n"
            );
            let _ = writeln!(r, "| scheme | downlink latency [s] | round time [s] | time for {} rounds [s] | final test accuracy |", fc.rounds.len());
            let _ = writeln!(r, "|---|---|---|---|---|");
            for (s, rt) in &fc.round_time_s {
                let _ = writeln!(
                    r,
                    "| {} | {} | {} | {} | {} |",
                    s.label(),
                    f(fc.downlink_latency_s.get(s).copied().flatten(), 3),
                    f(*rt, 3),
                    f(rt.map(|t| t * fc.rounds.len() as f64), 1),
                    f(fc.final_test_acc(), 4)
                );
            }
            let rt = |s| fc.round_time_s.get(&s).copied().flatten();
            let holds = match (
                rt(SchemeName::Rsma),
                rt(SchemeName::Mulp),
                rt(SchemeName::Noma),
            ) {
                (Some(a), Some(b), Some(n)) => Some(a <= b && b <= n),
                _ => None,
            };
            let _ = writeln!(
                r,
                "\nPaper: NOMA converges slowest in time, RSMA faster than MU-LP. Ours: the round-time ordering \
                 RSMA <= MU-LP <= NOMA {}. The curves against rounds are identical for all schemes (same seed, \
                 lossless delivery, docs/model/system.md); only the time axis differs. Rounds to reach the accuracy \
                 targets are in docs/model/learning.md.\n",
                verdict(holds)
            );
        }
        None => {
            let _ = writeln!(
                r,
                "Not run: no MNIST data (run `scripts/fetch-data`, or pass `--data DIR`).\n"
            );
        }
    }

    // Fig 5.
    let _ = writeln!(
        r,
        "## Fig 5: execution time\n\n![execution time](fig5_execution_time/execution_time.png)\n"
    );
    let _ = writeln!(
        r,
        "| case | RSMA [s] | MU-LP [s] | NOMA [s] |\n|---|---|---|---|"
    );
    for d in digests.values() {
        let w = |s| f(d.schemes.get(&s).map(|x| x.wall_seconds), 2);
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} |",
            d.title,
            w(SchemeName::Rsma),
            w(SchemeName::Mulp),
            w(SchemeName::Noma)
        );
    }
    let _ = writeln!(
        r,
        "\nPaper: RSMA needs the least execution time, NOMA the most. Ours: wall-clock time of each scheme's whole BCD \
         (platoon NMPC runs and downlink solves, the schemes run one after another on the whole machine), so it \
         mixes solver cost with the number of BCD proposals (backtracking steps included); compare with care.\n"
    );

    // Fig 6.
    let _ = writeln!(
        r,
        "## Fig 6: FEEL downlink latency against platoon size and transmit power\n"
    );
    let _ = writeln!(
        r,
        "Downlink-only on the stand-alone S1 trajectory of each platoon size (data `fig6_latency/fig6.csv`). \
         CSIT: `perfect` (eps = 0), `motion` (eq 12), and `fixed-0.05` (eps = 0.05 for every follower, a robustness check \
         beyond the paper, since eq 12's eps is tiny on these smooth trajectories).\n"
    );
    for csit in ["perfect", "motion", "fixed-0.05"] {
        let _ = writeln!(r, "![size {csit}](fig6_latency/latency_vs_size_{csit}.png) ![power {csit}](fig6_latency/latency_vs_power_{csit}.png)\n");
    }
    let lat = |k: usize, p: f64, csit: &str, s: SchemeName| {
        points
            .iter()
            .find(|x| x.vehicles == k && x.power_dbm == p && x.csit == csit && x.scheme == s)
            .and_then(|x| x.latency_s)
    };
    let _ = writeln!(r, "| CSIT | followers | P [dBm] | RSMA [s] | MU-LP [s] | NOMA [s] |\n|---|---|---|---|---|---|");
    let mut rows: Vec<(&str, usize, f64)> = Vec::new();
    for csit in ["perfect", "motion", "fixed-0.05"] {
        for &k in &plan.sizes {
            rows.push((csit, k, c.downlink.power_dbm));
        }
        for &p in &plan.powers_dbm {
            if p != c.downlink.power_dbm {
                rows.push((csit, c.scenario.vehicles, p));
            }
        }
    }
    let (mut rs_le_mu, mut mu_le_no, mut n) = (0, 0, 0);
    for (csit, k, p) in rows {
        let (a, b, d) = (
            lat(k, p, csit, SchemeName::Rsma),
            lat(k, p, csit, SchemeName::Mulp),
            lat(k, p, csit, SchemeName::Noma),
        );
        let never = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.2}"));
        let _ = writeln!(
            r,
            "| {csit} | {} | {p} | {} | {} | {} |",
            k - 1,
            never(a),
            never(b),
            never(d)
        );
        n += 1;
        let le = |x: Option<f64>, y: Option<f64>| match (x, y) {
            (Some(x), Some(y)) => x <= y + 1e-9,
            (Some(_), None) => true,
            (None, None) => true,
            (None, Some(_)) => false,
        };
        rs_le_mu += le(a, b) as usize;
        mu_le_no += le(b, d) as usize;
    }
    let _ = writeln!(
        r,
        "\nPaper: NOMA has the highest latency, RSMA the lowest; latency falls with power; imperfect CSIT raises MU-LP's \
         and NOMA's latency and widens the gap. Ours: RSMA <= MU-LP at {rs_le_mu} of {n} points, MU-LP <= NOMA at \
         {mu_le_no} of {n} points (\"never\" = not delivered within T; latencies are whole slots of 50 ms, so equal \
         values are common when RS's gain is under one slot).\n"
    );

    // Figs 9-11.
    if let Some(d) = digests.get("fig3_s1") {
        let _ = writeln!(r, "## Figs 9-11: convergence (S1)\n");
        let _ = writeln!(r, "![bcd](fig9_11_convergence/fig9a_bcd_objective.png)\n\n![sca](fig9_11_convergence/fig10a_sca_objective.png)\n\n![mpc](fig9_11_convergence/fig11a_mpc_objective.png)\n");
        let _ = writeln!(r, "| scheme | BCD proposals (accepted) | SCA iterations, slot 0 | NMPC solver iterations, step 0 (IPOPT) |\n|---|---|---|---|");
        for (s, x) in &d.schemes {
            let acc = x.bcd.iter().filter(|i| i.accepted).count();
            let _ = writeln!(
                r,
                "| {} | {} ({}) | {} | {} |",
                s.label(),
                x.bcd.len() - 1,
                acc - 1,
                x.sca_log.len(),
                x.mpc_log.len()
            );
        }
        let _ = writeln!(
            r,
            "\nPaper: the BCD objective saturates after about 3 iterations, SCA after 4, MPC after 5. Ours: the \
             counts above. The BCD is safeguarded (a proposal that raises the objective is rejected and retried with \
             the communication weights scaled down, up to `bcd.backtracking` times; the loop ends when none is \
             accepted, docs/model/system.md), so its objective never increases. Where every proposal is rejected \
             (NOMA here), the coupling term of eq 31 raises the closed-loop control cost more than it lowers the \
             CSIT penalty at every scale tried; the numbers are in each case's `bcd.csv`.\n"
        );
    }
    r
}
