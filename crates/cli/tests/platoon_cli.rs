//! `rsma-iov platoon simulate`: outputs, re-simulation from the CSV, and bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rsma-iov"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rsma-platoon-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run rsma-iov")
}

fn assert_clean_failure(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure, stderr: {err}");
    assert!(err.contains(needle), "stderr lacks `{needle}`: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
}

#[test]
fn simulate_writes_every_output_and_the_csv_resimulates() {
    let out = tmp("s2");
    let o = run(&[
        "platoon",
        "simulate",
        "--scenario",
        "s2",
        "--vehicles",
        "4",
        "--weather",
        "rain",
        // Reproducible mode: no wall-clock limit, so the test does not depend on machine load.
        "--no-time-limit",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "trajectory.csv",
        "scenario.json",
        "summary.json",
        "solver_log.json",
        "trajectories.png",
        "heading.png",
        "velocity.png",
        "acceleration.png",
        "steering.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(
        csv.lines().next().unwrap(),
        "t,vehicle,x,y,heading,velocity,acceleration,steering"
    );
    assert_eq!(csv.lines().count(), 1 + 4 * 101);
    let traj = rsma_platoon::io::parse_trajectory_csv(&csv, 0.05).unwrap();
    let s = rsma_platoon::Scenario::s2(4).unwrap();
    assert!(
        rsma_platoon::stats::resimulation_error(&s, rsma_platoon::YawModel::Standard, &traj)
            <= 1e-6
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["median", "p95", "max"] {
        assert!(summary["solve_ms"][key].as_f64().unwrap() > 0.0);
    }
    assert_eq!(summary["failed_steps"], 0);
    assert_eq!(summary["step_status"]["steps"], 100);
    assert_eq!(summary["converged_everywhere"], true);
    let counts: rsma_platoon::StepStatusCounts =
        serde_json::from_value(summary["step_status"].clone()).unwrap();
    assert_eq!(counts.optimal + counts.acceptable, 100);
    assert!(summary["min_vehicle_distance_m"].as_f64().unwrap() > 0.3 - 2e-3);
    assert!(summary["closed_loop_cost"].as_f64().unwrap() > 0.0);
    for q in ["heading", "velocity", "acceleration", "steering"] {
        assert!(summary[q]["mean"].is_number() && summary[q]["variance"].is_number());
    }
    assert_eq!(summary["task_completed"], true);
    let scen: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scenario.json")).unwrap()).unwrap();
    for key in [
        "dt",
        "steps",
        "lane_width",
        "lane_centers_y",
        "vehicle",
        "bounds",
        "weather",
        "obstacles",
        "no_lane_change_zone",
        "target_lane_y",
    ] {
        assert!(scen.get(key).is_some(), "scenario.json lacks {key}");
    }
    assert_eq!(scen["weather"], "rain");
    assert_eq!(scen["no_lane_change_zone"]["x_start"], 70.0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_input_gives_a_clear_error_and_non_zero_exit() {
    let out = tmp("bad");
    let o = out.to_str().unwrap();
    assert_clean_failure(
        &run(&[
            "platoon",
            "simulate",
            "--scenario",
            "s1",
            "--vehicles",
            "11",
            "--out",
            o,
        ]),
        "vehicles",
    );
    assert_clean_failure(
        &run(&[
            "platoon",
            "simulate",
            "--scenario",
            "s1",
            "--vehicles",
            "1",
            "--out",
            o,
        ]),
        "2..=10",
    );
    assert_clean_failure(
        &run(&["platoon", "simulate", "--scenario", "s3", "--out", o]),
        "unknown scenario",
    );
    assert_clean_failure(
        &run(&[
            "platoon",
            "simulate",
            "--scenario",
            "s1",
            "--weather",
            "fog",
            "--out",
            o,
        ]),
        "weather",
    );
    // A scenario file whose obstacle blocks all three lanes: no way through.
    let first = tmp("first");
    let ok = run(&[
        "platoon",
        "simulate",
        "--scenario",
        "s1",
        "--steps",
        "2",
        "--no-plots",
        "--no-time-limit",
        "--out",
        first.to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let mut scen: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(first.join("scenario.json")).unwrap())
            .unwrap();
    scen["steps"] = serde_json::json!(100);
    scen["obstacles"] = serde_json::json!([{"polygon": [[60.0, -1.85], [100.0, -1.85], [100.0, 9.25], [60.0, 9.25]]}]);
    let file = first.join("blocked.json");
    std::fs::write(&file, serde_json::to_string(&scen).unwrap()).unwrap();
    assert_clean_failure(
        &run(&[
            "platoon",
            "simulate",
            "--scenario",
            file.to_str().unwrap(),
            "--out",
            o,
        ]),
        "no way through",
    );
    assert!(
        !Path::new(&out).join("summary.json").exists(),
        "no output for a rejected scenario"
    );
    let _ = std::fs::remove_dir_all(&first);
}

fn write_scenario(name: &str, k: &str) -> (PathBuf, PathBuf) {
    let dir = tmp(name);
    let ok = run(&[
        "platoon",
        "simulate",
        "--scenario",
        "s2",
        "--vehicles",
        k,
        "--steps",
        "2",
        "--no-plots",
        "--no-time-limit",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let file = dir.join("scenario.json");
    (dir, file)
}

#[test]
fn a_scenario_file_sets_the_vehicle_count_and_a_disagreeing_flag_is_an_error() {
    let (dir, file) = write_scenario("file", "5");
    let out = dir.join("again");
    let o = run(&[
        "platoon",
        "simulate",
        "--scenario",
        file.to_str().unwrap(),
        "--no-plots",
        "--no-time-limit",
        "--steps",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["vehicles"], 5);
    assert_eq!(summary["scenario"], "s2");
    // The re-written scenario.json equals the one it was read from (S2 solid lines included).
    assert_eq!(
        std::fs::read_to_string(&file).unwrap(),
        std::fs::read_to_string(out.join("scenario.json")).unwrap()
    );
    let o = run(&[
        "platoon",
        "simulate",
        "--scenario",
        file.to_str().unwrap(),
        "--vehicles",
        "3",
        "--out",
        dir.join("bad").to_str().unwrap(),
    ]);
    assert_clean_failure(&o, "vehicles = 5");
    assert_clean_failure(&o, "3 were requested");
    assert!(!dir.join("bad").exists(), "no output for a rejected run");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scenario_file_with_an_unknown_field_is_rejected() {
    let (dir, file) = write_scenario("typo", "4");
    let mut scen: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    scen["target_lane"] = serde_json::json!(0.0);
    let typo = dir.join("typo.json");
    std::fs::write(&typo, scen.to_string()).unwrap();
    let o = run(&[
        "platoon",
        "simulate",
        "--scenario",
        typo.to_str().unwrap(),
        "--out",
        dir.join("bad").to_str().unwrap(),
    ]);
    assert_clean_failure(&o, "unknown field `target_lane`");
    assert_clean_failure(&o, "target_lane_y");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Flags with a fixed set of values are value enums: --help lists them and the default.
#[test]
fn weather_and_solver_are_value_enums_listed_in_help() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rsma-iov"))
        .args(["platoon", "simulate", "--help"])
        .output()
        .expect("binary runs");
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(help.contains("[possible values: dry, rain]"), "{help}");
    assert!(
        help.contains("[default: open]") && help.contains("ipopt"),
        "{help}"
    );
}
