use rsma_learning::metrics::MetricsRow;
use rsma_learning::{scheme_curves, ComputeTime, DownlinkLatency, RoundTiming};

fn row(round: usize, acc: f64, compute: f64) -> MetricsRow {
    MetricsRow {
        round,
        train_loss: 1.0 / round as f64,
        val_loss: None,
        val_acc: None,
        test_loss: Some(0.1),
        test_acc: Some(acc),
        elapsed_s: 0.0,
        compute_s: compute,
    }
}

#[test]
fn one_learning_curve_maps_onto_each_schemes_time_axis() {
    let rows: Vec<MetricsRow> = (1..=4)
        .map(|r| row(r, 0.5 + 0.1 * r as f64, 0.01 * r as f64))
        .collect();
    let fast = RoundTiming {
        scheme: "rsma".into(),
        downlink: DownlinkLatency::Constant(0.2),
        compute: ComputeTime::Constant(0.05),
        uplink_s: 0.01,
    };
    let slow = RoundTiming {
        scheme: "noma".into(),
        downlink: DownlinkLatency::PerRound(vec![0.5, 0.6]),
        compute: ComputeTime::Measured,
        uplink_s: 0.0,
    };
    let pts = scheme_curves(&rows, &[fast.clone(), slow.clone()]);
    assert_eq!(pts.len(), 8);
    let (a, b): (Vec<_>, Vec<_>) = pts.iter().partition(|p| p.scheme == "rsma");
    // Same accuracy per round for both schemes; only time differs.
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.round, x.test_acc), (y.round, y.test_acc));
        assert!(x.time_s < y.time_s);
    }
    // Accumulated time = sum of per-round times.
    assert!((a[3].time_s - 4.0 * 0.26).abs() < 1e-12);
    let expect_b: f64 = [0.5 + 0.01, 0.6 + 0.02, 0.6 + 0.03, 0.6 + 0.04]
        .iter()
        .sum();
    assert!(
        (b[3].time_s - expect_b).abs() < 1e-12,
        "per-round list repeats its last entry"
    );
    assert!(a.windows(2).all(|w| w[1].time_s > w[0].time_s));
    assert!(RoundTiming {
        uplink_s: -1.0,
        ..fast
    }
    .validate()
    .is_err());
    assert!(RoundTiming {
        downlink: DownlinkLatency::PerRound(vec![]),
        ..slow
    }
    .validate()
    .is_err());
}
