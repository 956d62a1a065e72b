//! Strict input: a misspelt field in a file a person writes is an
//! error that names it, its line and the closest known field — never a silent default.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::session::SessionConfig;
use pourlab::session::file::{FileError, SessionFile};

fn config_error(text: &str) -> String {
    let e = ron::from_str::<SessionConfig>(text).unwrap_err();
    let (line, col, msg) = pourlab::error::ron_error(&e, text);
    format!("{line}:{col}: {msg}")
}

#[test]
fn a_misspelt_config_field_is_an_error_naming_it_and_the_closest_field() {
    let e = config_error("(\n name: \"x\",\n sede: 7,\n)");
    assert!(e.starts_with("3:") && e.contains("unknown field `sede`") && e.contains("did you mean `seed`?"), "{e}");
    let e = config_error("(schedule: (task: (geometry: (neck_radus_m: 0.016))))");
    assert!(e.contains("`neck_radus_m`") && e.contains("did you mean `neck_radius_m`?"), "{e}");
    let e = config_error("(gremlins: 1)");
    assert!(e.contains("unknown field `gremlins`") && e.contains("known fields: name, seed"), "{e}");
    // the shipped configuration spells every field right
    ron::from_str::<SessionConfig>(include_str!("../sessions/sim-robot.ron")).unwrap();
}

#[test]
fn session_files_are_strict_too_and_old_versions_still_load() {
    let text = include_str!("../sessions/example-session.ron");
    let bad = text.replacen("fill_g:", "fil_g:", 1);
    match SessionFile::from_ron(&bad) {
        Err(FileError::Parse { line, message, .. }) => {
            assert!(line > 1 && message.contains("did you mean `fill_g`?"), "{line}: {message}");
        }
        other => panic!("{other:?}"),
    }
    SessionFile::from_ron(include_str!("fixtures/session-v1.ron")).unwrap();
    SessionFile::from_ron(include_str!("fixtures/session-v2.ron")).unwrap();
}

#[test]
fn a_fraction_where_a_count_belongs_is_named_not_an_expected_comma() {
    let e = config_error("(\n schedule: (\n  task: (dmp: (kernels: 15.5)),\n ),\n)");
    assert!(e.starts_with("3:") && e.contains("`15.5` is not a whole number"), "{e}");
}

/// Every field name written in `text` (identifiers followed by `:`), outside comments and
/// strings, with its byte offset.
fn field_names(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let b = line.as_bytes();
        let (mut i, mut in_str) = (0, false);
        while i < b.len() {
            match b[i] {
                b'"' => in_str = !in_str,
                b'/' if !in_str && b.get(i + 1) == Some(&b'/') => break,
                c if !in_str
                    && (c.is_ascii_lowercase() || c == b'_')
                    && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) =>
                {
                    let start = i;
                    while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                        i += 1;
                    }
                    let rest = line[i..].trim_start();
                    if rest.starts_with(':') {
                        out.push((offset + start, line[start..i].to_string()));
                    }
                    continue;
                }
                _ => {}
            }
            i += 1;
        }
        offset += line.len();
    }
    out
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// A random single-field typo (a letter inserted anywhere in any field name) in each
    /// shipped config is refused, naming the misspelt field.
    #[test]
    fn a_typo_in_any_field_of_a_shipped_config_is_refused_by_name(pick in 0usize..10_000, at in 0usize..64, letter in 0u8..26) {
        let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/sessions/sim-robot.ron");
        let text = std::fs::read_to_string(shipped).unwrap();
        proptest::prop_assert!(ron::from_str::<SessionConfig>(&text).is_ok());
        let fields = field_names(&text);
        proptest::prop_assert!(fields.len() > 50, "found {} fields", fields.len());
        let (start, name) = &fields[pick % fields.len()];
        let k = at % (name.len() + 1);
        let typo = format!("{}{}{}", &name[..k], (b'a' + letter) as char, &name[k..]);
        let known: std::collections::BTreeSet<&str> = fields.iter().map(|(_, n)| n.as_str()).collect();
        proptest::prop_assume!(!known.contains(typo.as_str()));
        let bad = format!("{}{typo}{}", &text[..*start], &text[start + name.len()..]);
        let e = config_error(&bad);
        proptest::prop_assert!(e.contains(&format!("unknown field `{typo}`")), "{name} -> {typo}: {e}");
    }
}
