mod common;

use rsma_learning::dataset::{load_dir, SplitRule};
use rsma_learning::idx::{self, IdxError, IdxImages};

fn images() -> IdxImages {
    let d = common::synthetic(7, 5, 1);
    IdxImages {
        count: 7,
        rows: 5,
        cols: 5,
        pixels: d.pixels,
    }
}

#[test]
fn round_trip_raw_and_gzip() {
    let dir = tempfile::tempdir().unwrap();
    let im = images();
    let labels: Vec<u8> = (0..7).map(|i| (i * 3 % 10) as u8).collect();
    for gz in [false, true] {
        let pi = dir.path().join(format!("im{gz}"));
        let pl = dir.path().join(format!("lb{gz}"));
        idx::write_images(&pi, &im, gz).unwrap();
        idx::write_labels(&pl, &labels, gz).unwrap();
        let (im2, lb2) = idx::read_pair(&pi, &pl, 10).unwrap();
        assert_eq!(im2, im);
        assert_eq!(lb2, labels);
        let first = std::fs::read(&pi).unwrap();
        assert_eq!(first.starts_with(&[0x1f, 0x8b]), gz, "gzip iff requested");
    }
}

fn write_raw(path: &std::path::Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn rejects_wrong_magic_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("labels-as-images");
    idx::write_labels(&p, &[1, 2, 3], false).unwrap();
    let err = idx::read_images(&p).unwrap_err();
    assert!(
        matches!(
            err,
            IdxError::BadMagic {
                found: 0x801,
                expected: 0x803,
                ..
            }
        ),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("labels-as-images") && msg.contains("magic"),
        "{msg}"
    );
}

#[test]
fn rejects_truncated_and_trailing_data() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("im");
    idx::write_images(&p, &images(), false).unwrap();
    let full = std::fs::read(&p).unwrap();
    for cut in [3, 10, full.len() - 1] {
        write_raw(&p, &full[..cut]);
        let err = idx::read_images(&p).unwrap_err();
        assert!(
            matches!(err, IdxError::Truncated { .. }),
            "cut {cut}: {err}"
        );
        assert!(err.to_string().contains("truncated"));
    }
    let mut long = full.clone();
    long.push(0);
    write_raw(&p, &long);
    assert!(matches!(
        idx::read_images(&p).unwrap_err(),
        IdxError::TrailingBytes { found: 1, .. }
    ));
    // A truncated gzip stream is an error too, not a short data set.
    let pg = dir.path().join("im.gz");
    idx::write_images(&pg, &images(), true).unwrap();
    let gz = std::fs::read(&pg).unwrap();
    write_raw(&pg, &gz[..gz.len() / 2]);
    assert!(idx::read_images(&pg).is_err());
}

#[test]
fn rejects_label_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lb");
    idx::write_labels(&p, &[0, 9, 10, 3], false).unwrap();
    let err = idx::read_labels(&p, 10).unwrap_err();
    assert!(
        matches!(
            err,
            IdxError::LabelOutOfRange {
                index: 2,
                label: 10,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("out of range"));
}

#[test]
fn rejects_count_mismatch_and_missing_files() {
    let dir = tempfile::tempdir().unwrap();
    let pi = dir.path().join("im");
    let pl = dir.path().join("lb");
    idx::write_images(&pi, &images(), false).unwrap();
    idx::write_labels(&pl, &[1, 2], false).unwrap();
    assert!(matches!(
        idx::read_pair(&pi, &pl, 10).unwrap_err(),
        IdxError::CountMismatch {
            n_images: 7,
            n_labels: 2,
            ..
        }
    ));
    let err = load_dir(dir.path(), SplitRule::Random, 0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("train-images-idx3-ubyte") && err.contains("fetch-data"),
        "{err}"
    );
}

#[test]
fn load_dir_splits_one_sixth_for_validation() {
    let dir = tempfile::tempdir().unwrap();
    let train = common::synthetic(60, 28, 2);
    let test = common::synthetic(12, 28, 3);
    common::write_dir(dir.path(), &train, &test, true);
    let s = load_dir(dir.path(), SplitRule::Random, 5).unwrap();
    assert_eq!((s.train.len(), s.val.len(), s.test.len()), (50, 10, 12));
    assert_eq!(s.test, test);
    // Train and validation partition the file: same multiset of images.
    let mut a: Vec<&[u8]> = (0..50)
        .map(|i| s.train.image(i))
        .chain((0..10).map(|i| s.val.image(i)))
        .collect();
    let mut b: Vec<&[u8]> = (0..60).map(|i| train.image(i)).collect();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    // FirstN: the first n images in file order, validation the last sixth.
    let f = load_dir(dir.path(), SplitRule::FirstN(8), 5).unwrap();
    assert_eq!(f.train, train.subset(&(0..8).collect::<Vec<_>>()));
    assert_eq!(f.val, train.subset(&(50..60).collect::<Vec<_>>()));
}
