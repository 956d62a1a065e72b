//! The README's findings table is the output of `pourlab experiment findings --runs 20
//! --seed 1`, and that output is byte-identical on one and two threads.

use std::process::Command;

fn findings(threads: &str, dir: &std::path::Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["experiment", "findings", "--runs", "20", "--seed", "1", "--threads", threads])
        .arg("--out")
        .arg(dir)
        .output()
        .expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(dir.join("findings.md")).unwrap()
}

#[test]
fn readme_findings_table_is_the_commands_output_on_any_thread_count() {
    let (one, two) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let md = findings("1", one.path());
    assert_eq!(md, findings("2", two.path()));
    assert_eq!(
        std::fs::read(one.path().join("findings.csv")).unwrap(),
        std::fs::read(two.path().join("findings.csv")).unwrap()
    );
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    assert!(readme.contains(&md), "README's findings section is out of step; replace it with:\n{md}");
}
