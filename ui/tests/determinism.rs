//! Same seed ⇒ byte-identical CSV, whatever the number of worker threads.

use std::process::Command;

fn run(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab")).args(args).output().expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn experiments_are_byte_identical_on_one_and_two_threads() {
    let one = tempfile::tempdir().unwrap();
    let two = tempfile::tempdir().unwrap();
    for (name, runs) in [("fig5", "3"), ("compare", "2"), ("fig4", "1"), ("hoap3", "20"), ("fig7", "2")] {
        for (dir, threads) in [(&one, "1"), (&two, "2")] {
            run(&[
                "experiment",
                name,
                "--runs",
                runs,
                "--seed",
                "7",
                "--threads",
                threads,
                "--out",
                dir.path().to_str().unwrap(),
            ]);
        }
        let csv = format!("{name}.csv");
        let a = std::fs::read(one.path().join(&csv)).unwrap();
        let b = std::fs::read(two.path().join(&csv)).unwrap();
        assert!(a.len() > 100, "{csv} is too small to mean anything");
        assert!(a == b, "{csv} differs between 1 and 2 threads");
    }
    // hoap3 writes more than its main CSV: the other plane, the contours, the order comparison
    for csv in ["hoap3_pa10.csv", "hoap3_contour.csv", "hoap3_pa10_contour.csv", "hoap3_order.csv"] {
        let a = std::fs::read(one.path().join(csv)).unwrap();
        let b = std::fs::read(two.path().join(csv)).unwrap();
        assert!(a.len() > 100, "{csv} is too small to mean anything");
        assert!(a == b, "{csv} differs between 1 and 2 threads");
    }
    // and a different seed gives different numbers
    let other = tempfile::tempdir().unwrap();
    run(&["experiment", "fig5", "--runs", "3", "--seed", "8", "--out", other.path().to_str().unwrap()]);
    assert_ne!(
        std::fs::read(one.path().join("fig5.csv")).unwrap(),
        std::fs::read(other.path().join("fig5.csv")).unwrap()
    );
}
