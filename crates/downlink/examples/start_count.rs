//! Start-count study (issue 10, docs/design/downlink.md "Start count"): per number of starts,
//! the fraction of generated cases whose C0 is within 0.1% of the best found by any
//! configuration, and the time.
//!
//! `cargo run --release -p rsma-downlink --example start_count`
//! Environment: `STARTS` (default "1,2,4,8,16,32,64"), `FAMILY_SIZES` (default "10,10,10,12,60":
//! platoon geometries (x2 schemes), Rayleigh cases, lane cases, merging slots, random mix, and
//! optionally small random cases),
//! `STUDY_CSV` (a per-case CSV), RAYON_NUM_THREADS (cases run in parallel, each solve on one
//! thread).
use std::collections::BTreeMap;
use std::time::Instant;

use rayon::prelude::*;
use rsma_downlink::{rates, SolverSettings};

#[path = "common/families.rs"]
mod families;

struct Outcome {
    feasible: bool,
    c0: f64,
    seconds: f64,
    converged: bool,
    /// A feasible point that the from-scratch evaluator rejects, or whose C0 it does not
    /// reproduce.
    evaluator_rejects: bool,
}

fn list(var: &str, default: &str) -> Vec<usize> {
    std::env::var(var)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|x| x.trim().parse().expect("comma-separated integers"))
        .collect()
}

fn main() {
    let configs = list("STARTS", "1,2,4,8,16,32,64");
    let sizes = list("FAMILY_SIZES", "10,10,10,12,60");
    let mut cases = families::all(sizes[0], sizes[1], sizes[2], sizes[3], sizes[4]);
    cases.extend(families::small_mix(sizes.get(5).copied().unwrap_or(0)));
    let t0 = Instant::now();
    let results: Vec<Vec<Outcome>> = cases
        .par_iter()
        .map(|c| {
            configs
                .iter()
                .map(|&n| {
                    let s = SolverSettings::builder().starts(n).threads(1).build();
                    let t = Instant::now();
                    let sol = rsma_downlink::solve_slot(&c.problem, &s).expect("valid case");
                    let seconds = t.elapsed().as_secs_f64();
                    let evaluator_rejects = sol.feasible
                        && match sol.precoders.as_ref() {
                            Some(pre) => {
                                let r = rates::evaluate(&c.problem, pre).expect("evaluate");
                                let internal = sol.sca_multicast_bps.unwrap_or(f64::NAN);
                                !r.feasible
                                    || (internal - r.multicast_bps).abs()
                                        > 1e-9 * r.multicast_bps.abs().max(c.problem.bandwidth_hz)
                            }
                            None => true,
                        };
                    Outcome {
                        feasible: sol.feasible,
                        c0: if sol.feasible {
                            sol.multicast_bps
                        } else {
                            f64::NAN
                        },
                        seconds,
                        converged: sol.status.is_converged(),
                        evaluator_rejects,
                    }
                })
                .collect::<Vec<Outcome>>()
        })
        .inspect(|r: &Vec<Outcome>| {
            // progress: one line per finished case (C0 per config, Mbit/s, and seconds)
            let row: Vec<String> = r
                .iter()
                .map(|o| format!("{:.4}/{:.2}s", o.c0 / 1e6, o.seconds))
                .collect();
            eprintln!("{}", row.join(" "));
        })
        .collect();
    let wall = t0.elapsed().as_secs_f64();
    let best: Vec<Option<f64>> = results
        .iter()
        .map(|r| {
            r.iter()
                .filter(|o| o.feasible)
                .map(|o| o.c0)
                .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
        })
        .collect();
    let n_feasible = best.iter().filter(|b| b.is_some()).count();
    println!(
        "{} cases ({} with a feasible point in some configuration), configs {:?}, wall {:.0} s on {} threads",
        cases.len(),
        n_feasible,
        configs,
        wall,
        rayon::current_num_threads()
    );
    if let Ok(path) = std::env::var("STUDY_CSV") {
        let mut text = String::from("case,family");
        for n in &configs {
            text += &format!(",c0_{n},s_{n}");
        }
        text += "\n";
        for (c, r) in cases.iter().zip(&results) {
            text += &format!("{},{}", c.label, c.family);
            for o in r {
                text += &format!(",{},{:.4}", o.c0, o.seconds);
            }
            text += "\n";
        }
        std::fs::write(&path, text).expect("write STUDY_CSV");
    }
    let within = |i: usize, filter: &dyn Fn(usize) -> bool| {
        let idx: Vec<usize> = (0..cases.len())
            .filter(|&c| best[c].is_some() && filter(c))
            .collect();
        let ok = idx
            .iter()
            .filter(|&&c| {
                let o = &results[c][i];
                let b = best[c].expect("filtered");
                o.feasible && o.c0 >= b - 1e-3 * b.abs()
            })
            .count();
        (ok, idx.len())
    };
    println!("| starts | within 0.1% of best | worst gap | not converged | evaluator rejects | mean s/case | max s/case |");
    println!("|---|---|---|---|---|---|---|");
    for (i, n) in configs.iter().enumerate() {
        let (ok, tot) = within(i, &|_| true);
        let worst = (0..cases.len())
            .filter_map(|c| {
                let b = best[c]?;
                let o = &results[c][i];
                Some(if o.feasible {
                    (b - o.c0) / b.abs().max(1e-300)
                } else {
                    1.0
                })
            })
            .fold(0.0f64, f64::max);
        let nc = results
            .iter()
            .filter(|r| r[i].feasible && !r[i].converged)
            .count();
        let rej = results.iter().filter(|r| r[i].evaluator_rejects).count();
        let times: Vec<f64> = results.iter().map(|r| r[i].seconds).collect();
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        let max = times.iter().cloned().fold(0.0, f64::max);
        println!(
            "| {n} | {ok}/{tot} = {:.1}% | {:.3}% | {nc} | {rej} | {mean:.3} | {max:.2} |",
            100.0 * ok as f64 / tot.max(1) as f64,
            100.0 * worst
        );
    }
    let mut fams: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, c) in cases.iter().enumerate() {
        fams.entry(c.family).or_default().push(i);
    }
    println!("\nper family (within 0.1% of best):");
    print!("| starts |");
    for f in fams.keys() {
        print!(" {f} |");
    }
    println!();
    for (i, n) in configs.iter().enumerate() {
        print!("| {n} |");
        for idx in fams.values() {
            let (ok, tot) = within(i, &|c| idx.contains(&c));
            print!(" {ok}/{tot} |");
        }
        println!();
    }
    let infeasible_somewhere = (0..cases.len())
        .filter(|&c| best[c].is_some() && results[c].iter().any(|o| !o.feasible))
        .count();
    println!(
        "\ncases feasible in some configuration but infeasible in another: {infeasible_somewhere}"
    );
}
