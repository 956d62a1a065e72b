//! End-to-end tests of the `pourlab` binary: files written, numbers printed, bad input
//! reported with line and column.

use std::path::Path;
use std::process::{Command, Output};

fn pourlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pourlab")).args(args).output().expect("binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn fig2_writes_csv_and_png_and_reports_jumps() {
    let dir = tempfile::tempdir().unwrap();
    let o = pourlab(&["experiment", "fig2", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let jump = |order: &str| -> f64 {
        let line = text.lines().find(|l| l.starts_with(&format!("order {order}:"))).expect("jump line");
        line.split_whitespace().rev().nth(1).unwrap().parse().unwrap()
    };
    assert!(jump("2") > 10.0 * jump("3"), "{text}");
    let csv = std::fs::read_to_string(dir.path().join("fig2.csv")).unwrap();
    assert_eq!(csv.lines().next().unwrap(), "t,order,position,velocity,acceleration");
    assert_eq!(csv.lines().filter(|l| l.contains(",2,")).count(), 200);
    assert_eq!(csv.lines().filter(|l| l.contains(",3,")).count(), 200);
    let png = std::fs::read(dir.path().join("fig2.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn fit_demo_then_rollout_reproduces_the_shipped_demonstration() {
    let dir = tempfile::tempdir().unwrap();
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/demo-human.csv");
    let ron = dir.path().join("dmp.ron");
    for order in ["2", "3"] {
        for method in ["ls", "rls", "lwr"] {
            let o = pourlab(&[
                "fit-demo",
                demo,
                "--order",
                order,
                "--kernels",
                "15",
                "--method",
                method,
                "--tau",
                "2",
                "--out",
                ron.to_str().unwrap(),
                "--force",
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            let text = stdout(&o);
            assert!(text.contains("resampled"), "jittered timestamps are reported: {text}");
            for col in ["y", "z", "phi"] {
                let line = text.lines().find(|l| l.starts_with(&format!("{col}:"))).unwrap();
                let rms: f64 = line.split_whitespace().last().unwrap().parse().unwrap();
                assert!(rms < 0.05, "{order} {method} {col}: {rms}");
            }
        }
    }
    let traj = dir.path().join("traj.csv");
    let o = pourlab(&["rollout", ron.to_str().unwrap(), "--out", traj.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(&traj).unwrap();
    assert_eq!(csv.lines().next().unwrap(), "t,y,z,phi");
    assert_eq!(csv.lines().count(), 301);
}

#[test]
fn bad_demonstrations_are_reported_with_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.ron");
    let out = out.to_str().unwrap();
    let cases = [
        ("empty.csv", "", "the file is empty"),
        ("nocolumn.csv", "x,y\n0,1\n", "first column must be `t` (time in seconds), found `x`"),
        ("header.csv", "t\n0\n1\n2\n3\n4\n", "no DOF columns"),
        ("short.csv", "t,y\n0,1\n1,2\n", "at least 5"),
        ("nan.csv", "t,y\n0,1\n1,2\n2,x\n3,1\n4,1\n", "line 4, column `y`: `x` is not a number"),
        ("inf.csv", "t,y\n0,1\n1,inf\n2,1\n3,1\n4,1\n", "line 3, column `y`: inf is not finite"),
        ("time.csv", "t,y\n0,1\n1,2\n1,3\n3,1\n4,1\n", "line 4: time 1 s does not come after"),
        ("fields.csv", "t,y,z\n0,1,1\n1,2\n", "line 3"),
    ];
    for (name, text, expected) in cases {
        let path = write(dir.path(), name, text);
        let o = pourlab(&["fit-demo", &path, "--out", out]);
        assert!(!o.status.success(), "{name} accepted");
        let err = stderr(&o);
        assert!(err.contains(expected), "{name}: expected `{expected}` in:\n{err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

/// `fit-demo` keeps an existing `--out` unless `--force`, as `run` does.
#[test]
fn fit_demo_keeps_an_existing_out_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/demo-human.csv");
    let out = dir.path().join("dmp.ron");
    std::fs::write(&out, "mine").unwrap();
    let o = pourlab(&["fit-demo", demo, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("exists; choose another --out, or pass --force"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "mine", "the file is kept");
    let o = pourlab(&["fit-demo", demo, "--out", out.to_str().unwrap(), "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn corrupt_dmp_file_names_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "bad.ron", "(\n  params: (k: 36.0,\n  dofs: [oops]\n");
    let o = pourlab(&["rollout", &path, "--out", dir.path().join("t.csv").to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    // `params: (` is never closed, so `dofs` on line 3, column 3 is read as a field of the
    // DMP parameters: the message says so, where, and which field was meant
    assert!(err.contains("bad.ron:3:3:") && err.contains("unknown field `dofs`"), "{err}");
}

/// `pourlab experiment NAME --runs 20 --seed 1` (the README's robot figures): its
/// standard output, after checking it succeeded and wrote `NAME.csv` and `NAME.png`.
fn robot_figure_of_20_runs(name: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let o = pourlab(&["experiment", name, "--runs", "20", "--seed", "1", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [format!("{name}.csv"), format!("{name}.png")] {
        assert!(dir.path().join(&f).exists(), "{f}");
    }
    stdout(&o)
}

/// `experiment fig7-efficient` prints, beside the readings, the tests' true cost and the
/// verdict on the robot goal computed from it (the README's figures).
#[test]
fn fig7_efficient_prints_the_true_cost_and_the_verdict() {
    let out = robot_figure_of_20_runs("fig7-efficient");
    assert!(out.contains("fig7-efficient B: the tests' true cost (g not in the glass"), "{out}");
    assert!(out.contains("): missed — B 1.8 g (mean 11.9 g), A 1.1 g (mean 1.7 g); B's mean less A's +10.2 g, 95 % paired bootstrap interval over runs [+1.3, +21.5] g: excludes 0"), "{out}");
}

/// `experiment fig7-efficient-gp` is fig7-efficient with B's goal by the GP model: B's
/// label and the README's verdict for it (also pinned, with other seeds, in
/// `tests/efficient_compare.rs` on the same panels).
#[test]
fn fig7_efficient_gp_runs_the_goal_by_gp_beside_the_papers_learner() {
    let out = robot_figure_of_20_runs("fig7-efficient-gp");
    assert!(out.contains("fig7-efficient-gp B: PI²-CMA with the goal by GP"), "{out}");
    assert!(out.contains("): missed — B 1.5 g (mean 7.0 g), A 1.1 g (mean 1.7 g); B's mean less A's +5.2 g, 95 % paired bootstrap interval over runs [-0.1, +13.8] g: holds 0, not settled by these runs"), "{out}");
}

/// fig6–fig8 run through the session state machine; their CSV marks rejected readings.
#[test]
fn robot_figures_write_csv_with_gaps_and_png() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["fig6", "fig7", "fig8"] {
        let o = pourlab(&["experiment", name, "--out", dir.path().to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let csv = std::fs::read_to_string(dir.path().join(format!("{name}.csv"))).unwrap();
        assert_eq!(csv.lines().next().unwrap(), "panel,run,trial,epoch,kind,cost_g,rejected,true_cost_g");
        for line in csv.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 8, "{line}");
            assert_eq!(f[5].is_empty(), f[6] == "true", "a gap has no cost and vice versa: {line}");
            // an accepted reading is the true grams give or take the scale's ±10 g (and 0.1 g rounding)
            if !f[5].is_empty() {
                let (read, truth): (f64, f64) = (f[5].parse().unwrap(), f[7].parse().unwrap());
                assert!((read - truth).abs() <= 10.05, "{line}");
            }
        }
        let png = std::fs::read(dir.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}

#[test]
fn hoap3_writes_both_planes_and_the_value_field() {
    let dir = tempfile::tempdir().unwrap();
    let o = pourlab(&["experiment", "hoap3", "--runs", "2", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for csv in ["hoap3.csv", "hoap3_pa10.csv"] {
        let text = std::fs::read_to_string(dir.path().join(csv)).unwrap();
        assert_eq!(text.lines().next().unwrap(), "run,trial,attempt,reward");
        assert_eq!(text.lines().count(), 1 + 2 * 10 * 8, "{csv}: 2 runs × 10 paths × 8 attempts");
    }
    for csv in ["hoap3_contour.csv", "hoap3_pa10_contour.csv"] {
        let text = std::fs::read_to_string(dir.path().join(csv)).unwrap();
        assert_eq!(text.lines().next().unwrap(), "x_or_y,y_or_z,reward");
        assert_eq!(text.lines().count(), 1 + 41 * 41, "{csv}: a 41 × 41 grid");
    }
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("best sampled reward"), "{text}");
    assert!(text.contains("of the best sampled"), "{text}");
    for png in ["hoap3.png", "hoap3_field.png"] {
        assert_eq!(&std::fs::read(dir.path().join(png)).unwrap()[1..4], b"PNG");
    }
}

/// A user error prints one message with its causes and no backtrace, even with
/// `RUST_BACKTRACE=1`, and exits 1.
#[test]
fn a_user_error_prints_no_backtrace_whatever_rust_backtrace_says() {
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["run", "--resume", "surely-missing.ron", "--sim"])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.starts_with("error: cannot read surely-missing.ron"), "{err}");
    assert!(err.contains("because: "), "the cause is given: {err}");
    assert!(!err.to_lowercase().contains("backtrace") && !err.contains("(this command)"), "{err}");
    assert!(err.lines().count() <= 3, "{err}");
}

/// `tui` without a terminal and `gui` without a display say so in one line, name what
/// would work, and exit 2.
#[test]
fn wrong_modes_say_what_would_work_and_exit_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab")).args(["tui", "--demo"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("needs a terminal") && err.contains("pourlab run"), "{err}");
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["gui", "--demo"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("needs a display") && err.contains("pourlab tui"), "{err}");
}

/// `replay --tui --compare` is refused (the TUI draws one file), a missing compare file is
/// an error, and the file's own problems come before the mode's.
#[test]
fn replay_compare_in_the_tui_is_refused_and_a_missing_file_is_an_error() {
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/example-session.ron");
    let o = pourlab(&["replay", example, "--tui", "--compare", "surely-missing.ron"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot read surely-missing.ron"), "{}", stderr(&o));
    let o = pourlab(&["replay", example, "--tui", "--compare", example]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`--compare` is drawn by the GUI only"), "{}", stderr(&o));
}

/// A pour as CSV (times rounded to 4 decimals, as a spreadsheet would keep them): the
/// neck from the start pose to (y_end, -0.05) and the tilt to 2.2 rad in `duration_s`,
/// minimum-jerk profiles.
fn pour_csv(path: &Path, y_end: f64, duration_s: f64) {
    let n = (duration_s * 60.0).round() as usize;
    let mut text = String::from("t,y,z,phi\n");
    for i in 0..=n {
        let s = i as f64 / n as f64;
        let m = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let (y, z, phi) = (-0.18 + (y_end + 0.18) * m, 0.10 - 0.15 * m, 2.2 * m);
        text.push_str(&format!("{:.4},{y},{z},{phi}\n", i as f64 / 60.0));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn check_trajectory_reports_the_joints_and_refuses_what_the_arm_cannot_do() {
    let dir = tempfile::tempdir().unwrap();
    let ok = dir.path().join("pour.csv");
    pour_csv(&ok, -0.30, 3.0);
    let o = pourlab(&["check-trajectory", ok.to_str().unwrap()]);
    let out = stdout(&o);
    assert!(o.status.success(), "{}{}", out, stderr(&o));
    assert!(out.contains("181 samples") && out.contains("times put on the grid"), "{out}");
    for name in ["S1", "S2", "S3", "E1", "E2", "W1", "W2"] {
        assert!(out.lines().any(|l| l.starts_with(name)), "{name} missing:\n{out}");
    }
    assert!(
        out.contains("lowest manipulability") && out.trim_end().ends_with("every joint within its limits"),
        "{out}"
    );
    // the same pour in 0.4 s: too fast for S3 (and W2, and the tilt)
    let fast = dir.path().join("fast.csv");
    pour_csv(&fast, -0.30, 0.4);
    let o = pourlab(&["check-trajectory", fast.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("not executable") && err.contains("joint S3 too fast (limit 114.6°/s)"), "{err}");
    // a hardware config without an arm model says where one is
    let o = pourlab(&["check-trajectory", ok.to_str().unwrap(), "--hardware", "../hardware/pa10-lab.ron"]);
    assert!(stderr(&o).contains("hardware/pa10-lab-joints.ron"), "{}", stderr(&o));
    let o = pourlab(&["check-trajectory", ok.to_str().unwrap(), "--hardware", "../hardware/pa10-lab-joints.ron"]);
    assert!(o.status.success(), "{}", stderr(&o));
}
