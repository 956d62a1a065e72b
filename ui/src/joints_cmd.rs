//! `pourlab check-trajectory`: a task-space trajectory (CSV `t,y,z,phi`) through the
//! safety gate with the arm's kinematic model — per-joint ranges, margins, peak speeds and
//! accelerations, manipulability, and the gate's verdict.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use pourlab::kinematics::{ArmModel, JointPath, Joints};
use pourlab::session::safety::{self, Pose, SafetyLimits, Trajectory};
use pourlab_hardware::config::HardwareConfig;

use crate::{demo, front};

/// Largest difference (s) of a CSV time from the grid `i·dt` that counts as rounding.
const SNAP_S: f64 = 5e-4;

/// The report of a trajectory the gate passed, or an error naming every reason it refused.
/// The gate's limits are the hardware config's (which must have `limits.arm`), by default
/// the shipped limits with the PA-10 model; the current pose is taken to be the first
/// sample.
pub fn check(file: &Path, hardware: Option<&Path>) -> Result<String> {
    let limits = match hardware {
        Some(p) => {
            let cfg = HardwareConfig::load(p)?;
            if cfg.limits.arm.is_none() {
                bail!(
                    "{}: the hardware config has no kinematic model (limits.arm); hardware/pa10-lab-joints.ron has the \
                     PA-10's",
                    p.display()
                );
            }
            cfg.limits
        }
        None => SafetyLimits { arm: Some(Box::new(ArmModel::pa10())), ..SafetyLimits::default() },
    };
    let arm = limits.arm.as_deref().context("an arm model")?;
    let d = demo::read_demo(file)?;
    if d.names.len() != 3 {
        bail!("{}: a trajectory has the columns t,y,z,phi; this file has t,{}", file.display(), d.names.join(","));
    }
    // a CSV rounds its times: they are put on the grid i·dt (dt from the first and last
    // time) when every one is within SNAP_S of it, and the largest shift is reported
    let n = d.t.len();
    let dt_s = if n >= 2 { (d.t[n - 1] - d.t[0]) / (n - 1) as f64 } else { 0.0 };
    let shift_s = d.t.iter().enumerate().map(|(i, t)| (t - d.t[0] - i as f64 * dt_s).abs()).fold(0.0, f64::max);
    let snapped = d.t[0] == 0.0 && shift_s <= SNAP_S;
    let samples: Vec<[f64; 4]> = (0..n)
        .map(|i| {
            let t = if snapped { i as f64 * dt_s } else { d.t[i] };
            [t, d.columns[0][i], d.columns[1][i], d.columns[2][i]]
        })
        .collect();
    let trajectory = Trajectory { dt_s, samples };
    let from = trajectory.first_pose().unwrap_or(Pose::new(f64::NAN, f64::NAN, f64::NAN));
    // one inverse-kinematics solve: the table's path is the one the gate checks
    let solved = arm.solve_path(&trajectory.samples);
    let joints: Vec<Joints> = solved.iter().map(|p| p.joints).collect();
    let path = JointPath::new(arm, dt_s, &trajectory.samples, &solved);
    let mut report = table(arm, &path, trajectory.samples.len());
    if snapped && shift_s > 0.0 {
        report = format!("times put on the grid i·{dt_s:.6} s (the file's differ by up to {shift_s:.1e} s)\n{report}");
    }
    match safety::check_with_joints(trajectory, &limits, from, &joints) {
        Ok(_) => Ok(format!("{report}executable: every sample reached, every joint within its limits\n")),
        Err(refusal) => {
            let reasons: Vec<String> = refusal.violations.iter().map(|v| format!("  {v}")).collect();
            bail!("{report}not executable ({} reasons):\n{}", reasons.len(), reasons.join("\n"))
        }
    }
}

fn table(arm: &ArmModel, p: &JointPath, n: usize) -> String {
    let mut s = format!("{n} samples, dt {:.4} s; joint limits minus a {}° margin\n", p.dt_s, arm.margin_deg);
    let _ = writeln!(
        s,
        "joint  range over the path (°)   limits (°)          margin (°)  peak speed (°/s)   peak accel (°/s²)"
    );
    for r in front::joint_rows(arm, p) {
        let _ = writeln!(
            s,
            "{:<5}  [{:>8.1}, {:>8.1}]      [{:>6.1}, {:>6.1}]   {:>8.1}    {:>7.1} / {:<7.1}  {:>8.0} / {:<8.0}",
            r.name,
            r.low_deg,
            r.high_deg,
            r.min_deg,
            r.max_deg,
            r.margin_deg,
            r.speed_deg_s.0,
            r.speed_deg_s.1,
            r.accel_deg_s2.0,
            r.accel_deg_s2.1
        );
    }
    let _ = writeln!(s, "{}", front::joint_summary(arm, p));
    s
}
