//! `rsma-iov run | sweep` on bad input: a clear error naming the field, a non-zero exit.

use std::process::Command;

fn rsma(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rsma-iov"))
        .args(args)
        .output()
        .expect("binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write(name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("rsma-system-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn bad_configs_name_the_field_and_fail() {
    for (name, text, needle) in [
        (
            "unknown.toml",
            "[downlink]\nantenas = 4\n",
            "downlink.antenas",
        ),
        (
            "type.toml",
            "[scenario]\nvehicles = \"four\"\n",
            "scenario.vehicles",
        ),
        (
            "range.toml",
            "[scenario]\nvehicles = 12\n",
            "scenario.vehicles",
        ),
        (
            "eps.toml",
            "[downlink]\ncsit_error = 1.5\n",
            "downlink.csit_error",
        ),
        ("syntax.toml", "[downlink\n", "TOML"),
    ] {
        let path = write(name, text);
        let (ok, err) = rsma(&[
            "run",
            "--config",
            &path,
            "--out",
            "/nonexistent/never-written",
        ]);
        assert!(!ok, "{name} must fail");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
    let (ok, err) = rsma(&["run", "--config", "/no/such/file.toml"]);
    assert!(!ok && err.contains("/no/such/file.toml"), "{err}");
}

#[test]
fn bad_sweeps_fail_cleanly() {
    let path = write("sweep.toml", "[grid]\n\"scenario.vehicles\" = [3, 11]\n");
    let (ok, err) = rsma(&["sweep", "--config", &path, "--out", "/tmp/never"]);
    assert!(!ok && err.contains("scenario.vehicles=11"), "{err}");
    let (ok, err) = rsma(&["sweep", "--config", &path, "--shard", "2/2"]);
    assert!(!ok && err.contains("--shard"), "{err}");
}
