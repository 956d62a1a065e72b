//! Strict input at the command line: every input that used to be quietly misread
//! is refused with a non-zero exit and a message that names what is wrong — one row per
//! finding, input → message.

use std::path::Path;
use std::process::{Command, Output};

fn pourlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pourlab")).args(args).output().expect("binary runs")
}

fn root(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(file).to_str().unwrap().to_string()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// Runs `args`, which must fail, and checks that stderr holds every one of `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let o = pourlab(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} exited 0; stdout: {}", String::from_utf8_lossy(&o.stdout));
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}:\n{err}");
    }
    assert!(!err.contains("Os {") && !err.contains("Error(") && !err.contains("None"), "debug output: {err}");
}

#[test]
fn every_quietly_misread_input_is_refused_with_a_message_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("s.ron");
    let out = out.to_str().unwrap();
    let session = root("sessions/example-session.ron");
    let config = root("sessions/sim-robot.ron");
    let demo = root("sessions/demo-human.csv");
    let sede = write(d, "sede.ron", "(\n name: \"typo\",\n sede: 7,\n)\n");
    let neck = write(d, "neck.ron", "(schedule: (task: (geometry: (neck_radus_m: 0.016))))");
    let kernels = write(d, "kernels.ron", "(\n schedule: (\n  task: (dmp: (kernels: 15.5)),\n ),\n)\n");
    let dmp = d.join("dmp.ron");
    let dmp = dmp.to_str().unwrap();
    let fit = pourlab(&["fit-demo", &demo, "--order", "3", "--kernels", "10", "--tau", "2", "--out", dmp]);
    assert!(fit.status.success(), "{}", String::from_utf8_lossy(&fit.stderr));
    let empty = write(d, "empty.csv", "");
    let missing_png = d.join("no/such/folder/cost.png");

    // a misspelt config field is an error naming it, its line and the closest field
    refused(&["run", "--config", &sede, "--out", out, "--sim"], &["sede.ron:3:", "unknown field `sede`", "`seed`"]);
    refused(&["run", "--config", &neck, "--out", out, "--sim"], &["`neck_radus_m`", "did you mean `neck_radius_m`"]);
    // files of the wrong kind say what they are and what to run instead
    refused(
        &["run", "--config", &session, "--out", out, "--sim"],
        &["is a session file, but --config takes a session configuration", "pourlab run --resume"],
    );
    refused(&["check-session", &config], &["is a session configuration, but", "pourlab run --config"]);
    refused(&["check-session", dmp], &["is a DMP set, but", "pourlab rollout"]);
    refused(
        &["run", "--resume", &config, "--sim"],
        &["is a session configuration, but this command takes a session file"],
    );
    refused(&["rollout", &session, "--out", out], &["is a session file, but this command takes a DMP set"]);
    refused(
        &["fit-demo", &config, "--out", dmp],
        &["is a session configuration, but this command takes a demonstration"],
    );
    refused(&["replay", &demo], &["is a demonstration CSV, but", "pourlab fit-demo"]);
    // counts: 0 is refused where it is parsed
    refused(&["experiment", "fig5", "--runs", "0", "--out", out], &["--runs", "0 is not allowed: give 1 or more"]);
    refused(&["experiment", "fig5", "--threads", "0", "--out", out], &["--threads", "give 1 or more"]);
    refused(&["run", "--config", &config, "--out", out, "--sim", "--epochs", "0"], &["--epochs", "give 1 or more"]);
    // negative numbers reach the value check and are refused there, by name
    refused(
        &["fit-demo", &demo, "--tau", "-2", "--out", dmp],
        &["--tau", "-2 is not allowed: it must be finite and > 0"],
    );
    refused(&["experiment", "fig5", "--runs", "-1", "--out", out], &["--runs", "-1 is not allowed"]);
    // a fraction where a count belongs
    refused(&["run", "--config", &kernels, "--out", out, "--sim"], &["kernels.ron:3:", "`15.5` is not a whole number"]);
    // I/O errors name the path and what was being done, never a debug dump
    refused(
        &["check-session", &session, "--png", missing_png.to_str().unwrap()],
        &["creating the image", "no/such/folder/cost.png", "No such file or directory"],
    );
    refused(&["fit-demo", &empty, "--out", dmp], &["empty.csv: the file is empty", "t,y,z,phi"]);
}

#[test]
fn run_out_refuses_an_existing_file_and_points_an_unfinished_one_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.ron");
    let out_s = out.to_str().unwrap();
    let config = root("sessions/sim-robot.ron");
    // an unfinished session: abort after the first prompt (end of input)
    let mut child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["run", "--config", &config, "--out", out_s, "--sim", "--epochs", "1", "--quiet"])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    child.wait().unwrap();
    let before = std::fs::read(&out).expect("the aborted session was saved");
    refused(
        &["run", "--config", &config, "--out", out_s, "--sim", "--auto-accept"],
        &["exists and holds an unfinished session", &format!("pourlab run --resume {out_s}"), "--force"],
    );
    assert_eq!(std::fs::read(&out).unwrap(), before, "the refused run left the file alone");
    let o =
        pourlab(&["run", "--config", &config, "--out", out_s, "--sim", "--auto-accept", "--epochs", "1", "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(&["run", "--config", &config, "--out", out_s, "--sim", "--auto-accept"], &["holds a finished session"]);
    let other = dir.path().join("notes.txt");
    std::fs::write(&other, "lab notes").unwrap();
    refused(&["run", "--config", &config, "--out", other.to_str().unwrap(), "--sim"], &["notes.txt exists", "--force"]);
    assert_eq!(std::fs::read_to_string(&other).unwrap(), "lab notes");
}

#[test]
fn help_names_the_default_demo_and_run_help_lists_the_operator_keys() {
    let o = pourlab(&["--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("Without a subcommand") && text.contains("demo session"), "{text}");
    let o = pourlab(&["run", "--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    for key in ["a / r / t", "<grams>", "retry the trial", "skip the trial", "abort", "--force"] {
        assert!(text.contains(key), "run --help lacks {key:?}:\n{text}");
    }
}
