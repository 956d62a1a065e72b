//! How much of the paper's robot learning the joint gate lets through: fig7 and fig8 on
//! the simulated robot (through the session machine), run with the task-space gate alone,
//! with the PA-10 model (`ArmModel::pa10`) in the gate, and with the model's joint
//! accelerations limited as ARTE's convention would (full speed within 0.1 s), same seeds.
//! Prints a Markdown table (README, "The PA-10's kinematics") and, on stderr, what the
//! joint gate refused.
//!
//! `cargo run --release --example joint_gate -- [runs]`

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::experiments::robot::{self, RobotPanel};
use pourlab::kinematics::ArmModel;
use pourlab::session::record::TrialStatus;
use pourlab::session::safety::ViolationKind;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: u64 = std::env::args().nth(1).map(|a| a.parse()).transpose()?.unwrap_or(1);
    let mut panels: Vec<(String, RobotPanel)> = Vec::new();
    for p in robot::fig7() {
        panels.push((format!("fig7{}", p.panel), p));
    }
    for p in robot::fig8(None)? {
        panels.push((format!("fig8{}", p.panel), p));
    }
    println!(
        "| panel | gate | trials | attempts refused (joint / task space) | trials with no executable attempt | final spill (g, mean of last 3) |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, panel) in &panels {
        // 0: no arm model; 1: the defaults (full speed within 0.01 s); 0.1: ARTE's
        // convention (full speed within 0.1 s)
        for factor in [0.0, 1.0, 0.1] {
            let joints = factor > 0.0;
            let mut p = panel.clone();
            for s in &mut p.stages {
                let mut arm = ArmModel::pa10();
                for j in &mut arm.joints {
                    j.max_accel_deg_s2 *= factor;
                }
                s.safety.arm = joints.then_some(Box::new(arm));
            }
            let (mut trials, mut joint_ref, mut task_ref, mut none, mut spill) = (0, 0, 0, 0, Vec::new());
            let mut reasons = std::collections::BTreeMap::<String, usize>::new();
            for seed in 1..=runs {
                let run = robot::run_panel(&p, seed)?;
                trials += run.trials.len();
                for t in &run.trials {
                    for a in &t.tilt_attempts {
                        if let Some(r) = &a.refused {
                            let joint = r.violations.iter().any(|v| {
                                matches!(
                                    v.kind,
                                    ViolationKind::Unreachable { .. }
                                        | ViolationKind::JointOutOfRange { .. }
                                        | ViolationKind::JointTooFast { .. }
                                        | ViolationKind::JointTooAbrupt { .. }
                                        | ViolationKind::NearSingular { .. }
                                )
                            });
                            if joint {
                                joint_ref += 1
                            } else {
                                task_ref += 1
                            }
                            for v in &r.violations {
                                let k = format!("{:?}", v.kind);
                                let k = k.split(" {").next().unwrap_or("").to_string();
                                let j = v
                                    .kind
                                    .joint()
                                    .map(|j| format!(" {}", pourlab::kinematics::JOINT_NAMES[j]))
                                    .unwrap_or_default();
                                *reasons.entry(format!("{k}{j}")).or_default() += 1;
                            }
                        }
                    }
                    if t.status == TrialStatus::Skipped
                        && t.tilt_attempts.iter().all(|a| !a.passed || a.refused.is_some())
                    {
                        none += 1;
                    }
                }
                let costs: Vec<f64> = run.trials.iter().filter_map(|t| t.cost_g).collect();
                let tail = &costs[costs.len().saturating_sub(3)..];
                spill.push(tail.iter().map(|c| c.abs()).sum::<f64>() / tail.len().max(1) as f64);
            }
            let mean_spill = spill.iter().sum::<f64>() / spill.len() as f64;
            println!(
                "| {name} | {} | {trials} | {joint_ref} / {task_ref} | {none} | {mean_spill:.1} |",
                match factor {
                    0.0 => "task space only",
                    1.0 => "joints, default limits",
                    _ => "joints, accel = speed / 0.1 s",
                }
            );
            if joints {
                eprintln!("{name} x{factor}: {reasons:?}");
            }
        }
    }
    Ok(())
}
