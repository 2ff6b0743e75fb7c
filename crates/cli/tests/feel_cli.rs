//! `rsma-iov feel train`: outputs of a tiny run, resume, and clear errors on bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rsma_learning::idx::{write_images, write_labels, IdxImages};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rsma-iov"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("feel-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Four IDX files of `n_train` / `n_test` 28x28 images with class-dependent blocks.
fn write_data(dir: &Path, n_train: usize, n_test: usize, bad_label: bool) {
    for (n, im, lb) in [
        (
            n_train,
            "train-images-idx3-ubyte",
            "train-labels-idx1-ubyte",
        ),
        (n_test, "t10k-images-idx3-ubyte", "t10k-labels-idx1-ubyte"),
    ] {
        let mut pixels = vec![0u8; n * 784];
        let labels: Vec<u8> = (0..n).map(|i| (i * 7 % 10) as u8).collect();
        for (i, &c) in labels.iter().enumerate() {
            for r in 0..4 {
                pixels[i * 784 + (2 + 2 * c as usize + r) * 28 + 10] = 255;
            }
        }
        let mut labels = labels;
        if bad_label && im.starts_with("train") {
            labels[3] = 12;
        }
        write_images(
            &dir.join(im),
            &IdxImages {
                count: n,
                rows: 28,
                cols: 28,
                pixels,
            },
            false,
        )
        .unwrap();
        write_labels(&dir.join(lb), &labels, true).unwrap();
    }
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_fails_with(args: &[&str], needles: &[&str]) {
    let o = run(args);
    let e = stderr(&o);
    assert!(!o.status.success(), "{args:?} should fail");
    assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
    assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    for n in needles {
        assert!(e.contains(n), "{args:?}: stderr lacks `{n}`: {e}");
    }
}

#[test]
fn bad_input_gives_a_clear_error_and_exit_code_1() {
    let root = tmpdir("bad");
    let good = root.join("good");
    std::fs::create_dir_all(&good).unwrap();
    write_data(&good, 30, 6, false);
    let g = good.to_str().unwrap();
    assert_fails_with(
        &["feel", "train", "--data", g, "--split", "skewed"],
        &["--split", "dirichlet:A"],
    );
    assert_fails_with(
        &["feel", "train", "--data", g, "--split", "dirichlet:-1"],
        &["A > 0"],
    );
    assert_fails_with(
        &["feel", "train", "--data", g, "--vehicles", "0"],
        &["--vehicles"],
    );
    assert_fails_with(
        &["feel", "train", "--data", g, "--rounds", "0"],
        &["--rounds"],
    );
    assert_fails_with(&["feel", "train", "--data", g, "--lr=-0.1"], &["--lr"]);
    assert_fails_with(
        &["feel", "train", "--data", g, "--downlink-latency", "rsma"],
        &["NAME=SECONDS"],
    );
    assert_fails_with(
        &["feel", "train", "--data", g, "--vehicles", "40"],
        &["40 followers"],
    );
    let missing = root.join("nope");
    assert_fails_with(
        &["feel", "train", "--data", missing.to_str().unwrap()],
        &["--data", "not a directory"],
    );
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_fails_with(
        &["feel", "train", "--data", empty.to_str().unwrap()],
        &["train-images-idx3-ubyte", "fetch-data"],
    );
    let corrupt = root.join("corrupt");
    std::fs::create_dir_all(&corrupt).unwrap();
    write_data(&corrupt, 30, 6, true);
    assert_fails_with(
        &["feel", "train", "--data", corrupt.to_str().unwrap()],
        &["train-labels-idx1-ubyte", "out of range"],
    );
    // clap's own errors (unknown algorithm) also exit non-zero without a panic.
    let o = run(&["feel", "train", "--data", g, "--algorithm", "adam"]);
    assert!(!o.status.success() && stderr(&o).contains("fedsgd"));
}

#[test]
fn train_writes_metrics_predictions_and_per_scheme_times_and_resumes() {
    let root = tmpdir("ok");
    let data = root.join("data");
    std::fs::create_dir_all(&data).unwrap();
    write_data(&data, 48, 10, false);
    let out = root.join("out");
    let pred = root.join("pred.txt");
    let args = [
        "feel",
        "train",
        "--data",
        data.to_str().unwrap(),
        "--vehicles",
        "2",
        "--rounds",
        "3",
        "--batch",
        "8",
        "--eval-every",
        "2",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--predict-out",
        pred.to_str().unwrap(),
        "--downlink-latency",
        "rsma=0.1",
        "--downlink-latency",
        "noma=0.4",
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "round,train_loss,val_loss,val_acc,test_loss,test_acc,elapsed_s,compute_s"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    assert_eq!(
        rows.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(),
        ["1", "2", "3"]
    );
    assert!(
        rows[0][5].is_empty() && !rows[1][5].is_empty() && !rows[2][5].is_empty(),
        "evaluated rounds 2 and 3"
    );
    let p = std::fs::read_to_string(&pred).unwrap();
    assert_eq!(p.lines().count(), 10, "one prediction per t10k image");
    assert!(p.lines().all(|l| l.parse::<u8>().is_ok_and(|d| d < 10)));
    let fig4 = std::fs::read_to_string(out.join("fig4.csv")).unwrap();
    assert_eq!(fig4.lines().count(), 1 + 2 * 3);
    assert!(fig4
        .lines()
        .next()
        .unwrap()
        .starts_with("scheme,round,time_s"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["model_bits"], 53_227_840u64);

    // The same command again resumes from the checkpoint and reproduces the predictions.
    let o2 = run(&args);
    assert!(o2.status.success(), "{}", stderr(&o2));
    assert!(
        stderr(&o2).contains("resumed after round 3"),
        "{}",
        stderr(&o2)
    );
    assert_eq!(std::fs::read_to_string(&pred).unwrap(), p);
    // Other settings on the same OUT are refused rather than mixed.
    let mut other = args.to_vec();
    other[13] = "4"; // --seed
    assert_fails_with(&other, &["--fresh"]);
}
