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

/// The README's prose cannot contradict its generated table: every prose line that opens
/// with a finding's id in bold (`- **F5 …** — verdict`) names the verdict the generated
/// line "Verdicts under the default readings: …" gives it.
#[test]
fn readme_prose_verdicts_agree_with_the_generated_table() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let line = readme
        .lines()
        .find_map(|l| l.strip_prefix("Verdicts under the default readings: "))
        .expect("the generated verdict line is in the README");
    let verdicts: Vec<(&str, &str)> =
        line.trim_end_matches('.').split(", ").filter_map(|v| v.split_once(' ')).collect();
    assert!(verdicts.len() >= 10, "{verdicts:?}");
    let mut checked = 0;
    let is_id = |w: &str| {
        let mut c = w.chars();
        matches!(c.next(), Some('F' | 'C')) && c.next().is_some_and(|d| d.is_ascii_digit())
    };
    for prose in
        readme.lines().filter(|l| l.starts_with("- **") && is_id(l[4..].split_whitespace().next().unwrap_or("")))
    {
        let id = prose[4..].split_whitespace().next().unwrap();
        let (_, word) = verdicts.iter().find(|(i, _)| *i == id).unwrap_or_else(|| panic!("{id} is not in the table"));
        let said = prose.split("** — ").nth(1).unwrap_or("");
        assert!(said.starts_with(word), "the prose says `{said}` for {id}, the table `{word}`");
        checked += 1;
    }
    assert!(checked >= 10, "every finding has its prose line ({checked} found)");
}
