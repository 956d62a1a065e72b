//! Strict input (issue 12, first part): a misspelt field in a file a person writes is an
//! error that names it, its line and the closest known field — never a silent default.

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
