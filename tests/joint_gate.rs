//! The safety gate with the PA-10 model: a trajectory through a joint limit, one too fast
//! for the shoulder, one through a singularity and one out of reach are each refused with
//! the joint and the sample named; a trajectory that passes carries a joint path an
//! independent check (forward kinematics and the limits) accepts.

use pourlab::kinematics::{ArmModel, JOINT_NAMES, JOINTS};
use pourlab::session::safety::{self, AxisLimits, Pose, SafetyLimits, Trajectory, ViolationKind};
use pourlab::task::Range;

const DT_S: f64 = 1.0 / 60.0;
const START: Pose = Pose { y_m: -0.18, z_m: 0.10, phi_rad: 0.0 };

fn limits(arm: ArmModel) -> SafetyLimits {
    // task-space speeds and accelerations wide open: these tests are about the joints
    SafetyLimits {
        max_speed: AxisLimits::new(10.0, 10.0, 100.0),
        max_accel: AxisLimits::new(1000.0, 1000.0, 10_000.0),
        arm: Some(Box::new(arm)),
        ..SafetyLimits::default()
    }
}

fn move_to(to: Pose, duration_s: f64) -> Trajectory {
    let loose = limits(ArmModel::pa10());
    let t = safety::min_jerk_move(START, to, DT_S, &loose, 1.0, duration_s);
    assert!((t.duration_s() - duration_s).abs() < DT_S, "{}", t.duration_s());
    t
}

fn refused(t: Trajectory, l: &SafetyLimits) -> safety::Refusal {
    match safety::check(t, l, START) {
        Ok(safe) => panic!("passed: {:?}", safe.joints().map(|p| (p.min_manipulability, p.margin_deg))),
        Err(r) => r,
    }
}

/// Forward kinematics of every joint sample reproduces the trajectory, and every joint
/// keeps its limits minus the margin: what a bridge executing the joints would do.
fn independently_accepted(arm: &ArmModel, t: &Trajectory, joints: &[[f64; JOINTS]]) -> bool {
    joints.len() == t.samples.len()
        && t.samples.iter().zip(joints).all(|(s, q)| {
            let (pose, off_plane_m, off_rad) = arm.task_pose(&arm.neck(q));
            let within = (0..JOINTS).all(|j| {
                let d = q[j].to_degrees();
                d >= arm.joints[j].min_deg + arm.margin_deg && d <= arm.joints[j].max_deg - arm.margin_deg
            });
            let miss_m = (pose[0] - s[1]).hypot(pose[1] - s[2]).max(off_plane_m);
            let miss_rad = (pose[2] - s[3]).abs().max(off_rad);
            miss_m <= arm.tolerance_m && miss_rad <= arm.tolerance_rad && within
        })
}

#[test]
fn a_pour_the_arm_can_follow_passes_with_its_checked_joint_path() {
    let arm = ArmModel::pa10();
    let t = move_to(Pose::new(-0.30, -0.05, 2.2), 2.0);
    let safe = safety::check(t.clone(), &limits(arm.clone()), START).expect("inside the reach, slow");
    let path = safe.joints().expect("an arm model gives a joint path");
    assert!(independently_accepted(&arm, &t, &path.joints_rad));
    // continuous: no joint moves more than 2° between samples (1/60 s)
    for w in path.joints_rad.windows(2) {
        assert!((0..JOINTS).all(|j| (w[1][j] - w[0][j]).abs().to_degrees() < 2.0), "{w:?}");
    }
    assert!(path.peak_speed_deg_s.iter().all(|v| v.is_finite() && *v > 0.0));
    assert!(path.margin_deg.iter().all(|m| *m > arm.margin_deg));
    // without a model the same trajectory passes with no joint path
    let plain = SafetyLimits { arm: None, ..limits(arm) };
    assert!(safety::check(t, &plain, START).unwrap().joints().is_none());
}

#[test]
fn a_trajectory_through_a_joint_limit_is_refused_naming_the_joint_and_the_sample() {
    let mut arm = ArmModel::pa10();
    let t = move_to(Pose::new(-0.30, -0.05, 2.2), 2.0);
    let free = safety::check(t.clone(), &limits(arm.clone()), START).unwrap();
    let path = free.joints().unwrap();
    // S2's limit on the side it moves to set 2° beyond the farthest S2 of this path, its range as wide
    // as before (so the inverse kinematics, weighted by the ranges, finds the same path):
    // the path now runs into S2's 5° margin
    let j = 1;
    let width = arm.joints[j].max_deg - arm.joints[j].min_deg;
    let rising = path.joints_rad.last().unwrap()[j] > path.joints_rad[0][j];
    let (lo, hi) = if rising {
        (path.high_deg[j] + 2.0 - width, path.high_deg[j] + 2.0)
    } else {
        (path.low_deg[j] - 2.0, path.low_deg[j] - 2.0 + width)
    };
    arm.joints[j].min_deg = lo;
    arm.joints[j].max_deg = hi;
    let r = refused(t, &limits(arm));
    let v = r.find(|k| k == &ViolationKind::JointOutOfRange { joint: j, range_deg: Range::new(lo + 5.0, hi - 5.0) });
    let v = v.unwrap_or_else(|| panic!("{} named: {r}", JOINT_NAMES[j]));
    assert!(v.first_index > 0 && v.count > 0, "{v:?}");
    let text = v.to_string();
    let named = format!("joint {} outside", JOINT_NAMES[j]);
    assert!(text.starts_with(&named) && text.contains(&format!("at sample {}", v.first_index)), "{text}");
}

#[test]
fn a_move_too_fast_for_the_shoulder_is_refused_naming_the_joint_and_the_sample() {
    // 25 cm sideways in 0.4 s: ≈ 1.2 m/s at the neck, ≈ 1.7 rad/s at S1 (limit 1 rad/s)
    let t = move_to(Pose::new(-0.43, 0.10, 0.0), 0.4);
    let r = refused(t, &limits(ArmModel::pa10()));
    let v = r
        .find(|k| matches!(k, ViolationKind::JointTooFast { joint, .. } if *joint < 3))
        .expect("a shoulder joint named");
    let text = v.to_string();
    assert!(text.starts_with("joint S") && text.contains("too fast (limit 57.3°/s)"), "{text}");
    assert!(v.first_index > 0 && v.worst.abs() > 57.3, "{v:?}");
}

#[test]
fn a_trajectory_through_a_singularity_is_refused_naming_the_sample() {
    // the base moved back until the arm must stretch almost straight to reach the far end
    let mut arm = ArmModel::pa10();
    arm.base.xyz_m[0] = -1.08;
    arm.min_manipulability = 0.02;
    let t = move_to(Pose::new(-0.45, 0.10, 0.0), 3.0);
    let r = refused(t, &limits(arm));
    let v = r.find(|k| matches!(k, ViolationKind::NearSingular { .. })).expect("singularity named");
    assert!(v.first_index > 0 && v.worst < 0.02, "{v:?}\n{r}");
    assert!(r.to_string().contains(&format!("near a singularity at sample {}", v.first_index)), "{r}");
}

#[test]
fn a_trajectory_out_of_reach_is_refused_naming_the_first_sample_it_cannot_reach() {
    let mut arm = ArmModel::pa10();
    arm.base.xyz_m[0] = -1.05;
    let t = move_to(Pose::new(-0.60, 0.10, 0.0), 3.0);
    let n = t.samples.len();
    let r = refused(t, &limits(arm));
    let v = r.find(|k| matches!(k, ViolationKind::Unreachable { .. })).expect("unreachable named");
    assert!(v.first_index > 0 && v.first_index + v.count <= n && v.worst > 1.0, "{v:?}");
    assert!(r.to_string().contains(&format!("out of the arm's reach at sample {}", v.first_index)), "{r}");
}

#[test]
fn every_refusal_of_a_broken_model_names_its_field() {
    let mut arm = ArmModel::pa10();
    arm.joints[2].max_accel_deg_s2 = f64::NAN;
    let r = safety::check(move_to(Pose::new(-0.3, 0.0, 1.0), 2.0), &limits(arm), START).unwrap_err();
    assert!(r.to_string().contains("arm.joints[2].max_accel_deg_s2"), "{r}");
}

/// A whole simulated session with the joint gate on completes, and every trajectory it
/// uploads (trials and moves back to the start) carries a joint path that reproduces its
/// samples and keeps the limits.
#[test]
fn a_whole_session_with_the_joint_gate_uploads_only_checked_joint_paths() {
    use pourlab::session::config::{Policy, SessionConfig};
    use pourlab::session::machine::{Session, State};
    use pourlab::session::protocol::{Command, Event, OperatorEvent, RobotCommand};
    use pourlab::session::sim::{Harness, Logged, headless_operator};
    let arm = ArmModel::pa10();
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    cfg.safety.arm = Some(Box::new(arm.clone()));
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.save_hook = Some(Box::new(|_| Ok(())));
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(usize::MAX);
    assert_eq!(h.session.state(), State::Finished);
    let mut uploads = 0;
    for l in &h.log {
        if let Logged::Command(_, Command::Robot(RobotCommand::Upload { trajectory, .. })) = l {
            uploads += 1;
            let path = trajectory.joints().expect("checked joints");
            assert!(independently_accepted(&arm, trajectory.trajectory(), &path.joints_rad));
        }
    }
    assert!(uploads >= h.session.trials().len(), "{uploads} uploads for {} trials", h.session.trials().len());
}

/// The shipped joint-gated session config is `sessions/sim-robot.ron` with the PA-10 model
/// in its gate (and a name saying so), and agrees with the shipped hardware config's model.
#[test]
fn the_shipped_joint_session_is_the_robot_session_with_the_pa10_model() {
    use pourlab::session::config::SessionConfig;
    let joints: SessionConfig = ron::from_str(include_str!("../sessions/sim-robot-joints.ron")).unwrap();
    let plain: SessionConfig = ron::from_str(include_str!("../sessions/sim-robot.ron")).unwrap();
    assert_eq!(joints.safety.arm.as_deref(), Some(&ArmModel::pa10()));
    let mut same = joints.clone();
    same.safety.arm = None;
    same.name = plain.name.clone();
    assert_eq!(same, plain);
}
