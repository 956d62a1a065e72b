//! Protocol version 2: the client with an arm model asks for it, uploads the joint path it
//! checked (`JT` after every `PT`), and falls back to the Cartesian version 1 when a bridge
//! refuses 2; the bridge simulator checks the joints it gets, executes them and reports
//! its joints. The client core and the simulator are paired in virtual time, so the test
//! reads every line of the wire and checks the joints on it independently (Craig's
//! matrices of the cited DH table, not the crate's forward kinematics).

use nalgebra::{Matrix4, Vector3};
use pourlab::kinematics::{ArmModel, Joints};
use pourlab::pouring::PourGeometry;
use pourlab::session::protocol::{Motion, RequestId, RobotCommand, RobotEvent};
use pourlab::session::safety::{self, Pose, SafeTrajectory, SafetyLimits};
use pourlab_hardware::bench::Bench;
use pourlab_hardware::bridge::{BridgeMsg, ClientMsg, parse_bridge, parse_client};
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::robot::{ClientCore, RobotSettings};
use pourlab_hardware::sim_bridge::{BRIDGE_FAULTS, BridgeSim};

const START: Pose = Pose::new(-0.18, 0.10, 0.0);
const STEP_S: f64 = 0.005;

fn with_arm() -> SafetyLimits {
    SafetyLimits { arm: Some(Box::new(ArmModel::pa10())), ..SafetyLimits::default() }
}

fn sim(limits: SafetyLimits) -> BridgeSim {
    let spec = FaultSpec::parse("watchdog-s:5,heartbeat-s:0.1", BRIDGE_FAULTS).unwrap();
    BridgeSim::new(Bench::default(), PourGeometry::default(), 250.0, START, limits, spec, 7, 10.0)
}

/// The client core and the simulator wired together in virtual time; `wire` holds every
/// line the client sent.
struct Pair {
    client: ClientCore,
    bridge: BridgeSim,
    now_s: f64,
    wire: Vec<String>,
    events: Vec<RobotEvent>,
}

impl Pair {
    fn new(client_limits: SafetyLimits, bridge_limits: SafetyLimits) -> Self {
        let settings = RobotSettings { watchdog_s: 5.0, ..RobotSettings::default() };
        let mut p = Pair {
            client: ClientCore::new(client_limits, settings).unwrap(),
            bridge: sim(bridge_limits),
            now_s: 0.0,
            wire: Vec::new(),
            events: Vec::new(),
        };
        p.bridge.client_connected(0.0);
        p.client.connected(0.0);
        p
    }

    /// Runs until `done` holds for an event (at most `for_s` of virtual time).
    fn run_until(&mut self, for_s: f64, done: impl Fn(&RobotEvent) -> bool) -> bool {
        let end = self.now_s + for_s;
        while self.now_s < end {
            while let Some(l) = self.client.poll_transmit() {
                self.bridge.line_in(&l, self.now_s);
                self.wire.push(l);
            }
            while let Some(l) = self.bridge.poll_transmit(self.now_s) {
                self.client.line_in(&l, self.now_s);
            }
            let mut hit = false;
            while let Some(e) = self.client.poll_event() {
                hit |= done(&e);
                self.events.push(e);
            }
            if hit {
                return true;
            }
            self.now_s += STEP_S;
            self.client.handle_timeout(self.now_s);
            self.bridge.handle_timeout(self.now_s);
        }
        false
    }
}

fn pour() -> SafeTrajectory {
    let l = SafetyLimits { arm: Some(Box::new(ArmModel::pa10())), ..SafetyLimits::default() };
    let t = safety::min_jerk_move(START, Pose::new(-0.30, -0.05, 2.0), 1.0 / 60.0, &l, 0.5, 3.0);
    safety::check(t, &l, START).expect("a slow pour passes the gate with joints")
}

/// Craig's modified DH matrix (Introduction to Robotics, eq. 3.6).
fn craig(alpha: f64, d: f64, theta: f64) -> Matrix4<f64> {
    let (ca, sa, ct, st) = (alpha.cos(), alpha.sin(), theta.cos(), theta.sin());
    Matrix4::new(ct, -st, 0.0, 0.0, st * ca, ct * ca, -sa, -sa * d, st * sa, ct * sa, ca, ca * d, 0.0, 0.0, 0.0, 1.0)
}

/// The neck position and the bottle's axis of `q` by the OpenBionics table, the default
/// mounting and tool, written out without the crate's kinematics.
fn neck_by_table(q: &Joints) -> (Vector3<f64>, Vector3<f64>) {
    let h = std::f64::consts::FRAC_PI_2;
    let table = [(0.0, 0.317), (-h, 0.0), (h, 0.45), (-h, 0.0), (h, 0.48), (-h, 0.0), (h, 0.07)];
    let mut t = Matrix4::new_translation(&Vector3::new(-0.84, -0.20, -0.35));
    for ((alpha, d), theta) in table.iter().zip(q) {
        t *= craig(*alpha, *d, *theta);
    }
    // the neck 0.12 m along the flange's z; the bottle's axis along the flange's x
    let neck = t * nalgebra::Vector4::new(0.0, 0.0, 0.12, 1.0);
    let axis = t.fixed_view::<3, 1>(0, 0).into_owned();
    (neck.xyz(), axis)
}

/// Every upload on the wire: its `PT` samples and `JT` joints, by upload id.
fn uploads(wire: &[String]) -> Vec<(RequestId, Vec<[f64; 4]>, Vec<Joints>)> {
    let mut out: Vec<(RequestId, Vec<[f64; 4]>, Vec<Joints>)> = Vec::new();
    for line in wire {
        match parse_client(line).unwrap() {
            ClientMsg::Traj { id, .. } => out.push((id, Vec::new(), Vec::new())),
            ClientMsg::Pt { id, t_s, y_m, z_m, phi_rad, .. } => {
                let u = out.last_mut().filter(|u| u.0 == id).expect("PT inside its upload");
                u.1.push([t_s, y_m, z_m, phi_rad]);
            }
            ClientMsg::Jt { id, k, joints_rad } => {
                let u = out.last_mut().filter(|u| u.0 == id).expect("JT inside its upload");
                assert_eq!(u.1.len() as u64, k + 1, "JT {k} right after PT {k}");
                u.2.push(joints_rad);
            }
            _ => {}
        }
    }
    out
}

#[test]
fn a_client_with_an_arm_model_uploads_the_checked_joints_and_the_bridge_executes_them() {
    let mut p = Pair::new(with_arm(), with_arm());
    assert!(p.run_until(5.0, |e| matches!(e, RobotEvent::Ready)), "{:?}", p.events);
    assert!(p.wire[0].starts_with("HELLO ") && p.wire[0].ends_with(" 2"), "{:?}", p.wire[0]);
    assert_eq!(p.client.protocol_version(), 2);
    assert!(p.client.describe().contains("protocol 2, joints"), "{}", p.client.describe());
    // the hardware panels' devices line shows the arm's joints as the bridge reports them
    assert!(p.client.describe().contains("; joints S1 "), "{}", p.client.describe());
    // the bridge's joints at the start pose came with its STATE
    let at_start = p.client.joints().expect("JOINTS after STATE");
    let (neck, _) = neck_by_table(&at_start);
    assert!((neck - Vector3::new(0.0, START.y_m, START.z_m)).norm() < 1e-4, "{neck}");

    let traj = pour();
    let checked = traj.joints().unwrap().joints_rad.clone();
    p.client.command(&RobotCommand::Upload { id: RequestId(5), motion: Motion::Trial(0), trajectory: traj }, p.now_s);
    assert!(p.run_until(5.0, |e| matches!(e, RobotEvent::Accepted { .. })), "{:?}", p.events);
    p.client.command(&RobotCommand::Start { id: RequestId(6), motion: Motion::Trial(0) }, p.now_s);
    assert!(p.run_until(10.0, |e| matches!(e, RobotEvent::Done { .. })), "{:?}", p.events);

    // what the wire carried: every JT the joints the client checked, bit for bit, and an
    // independent reading of them puts the neck on every PT
    let ups = uploads(&p.wire);
    assert_eq!(ups.len(), 1);
    let (_, samples, joints) = &ups[0];
    assert_eq!(joints.len(), samples.len());
    assert_eq!(joints, &checked);
    let arm = ArmModel::pa10();
    for (s, q) in samples.iter().zip(joints) {
        let (neck, axis) = neck_by_table(q);
        assert!((neck - Vector3::new(0.0, s[1], s[2])).norm() < arm.tolerance_m, "{s:?}: {neck}");
        let want = Vector3::new(0.0, s[3].sin(), s[3].cos());
        assert!((axis - want).norm() < 2.0 * arm.tolerance_rad, "{s:?}: {axis}");
        for (j, (v, l)) in q.iter().zip(&arm.joints).enumerate() {
            let d = v.to_degrees();
            assert!(d >= l.min_deg + arm.margin_deg && d <= l.max_deg - arm.margin_deg, "joint {j} at {d}°");
        }
    }
    // the bridge ran the joints: it ends at the last one, and at its pose
    assert_eq!(p.client.joints(), Some(*joints.last().unwrap()));
    let Some(RobotEvent::Done { pose, .. }) = p.events.iter().rev().find(|e| matches!(e, RobotEvent::Done { .. }))
    else {
        unreachable!()
    };
    let last = samples.last().unwrap();
    assert!((pose.y_m - last[1]).abs() < 1e-6 && (pose.phi_rad - last[3]).abs() < 1e-6, "{pose:?}");
}

#[test]
fn a_bridge_without_joints_gets_the_cartesian_version_and_the_client_says_so() {
    let mut p = Pair::new(with_arm(), SafetyLimits::default());
    assert!(p.run_until(5.0, |e| matches!(e, RobotEvent::Ready)), "{:?}", p.events);
    let hellos: Vec<&String> = p.wire.iter().filter(|l| l.starts_with("HELLO")).collect();
    assert_eq!(hellos.len(), 2);
    assert!(hellos[0].ends_with(" 2") && hellos[1].ends_with(" 1"), "{hellos:?}");
    assert_eq!(p.client.protocol_version(), 1);
    assert!(p.client.last_problem().unwrap().contains("does its own inverse kinematics"));
    assert!(p.client.describe().contains("protocol 1, Cartesian"), "{}", p.client.describe());
    p.client.command(&RobotCommand::Upload { id: RequestId(5), motion: Motion::Trial(0), trajectory: pour() }, p.now_s);
    assert!(p.run_until(5.0, |e| matches!(e, RobotEvent::Accepted { .. })), "{:?}", p.events);
    let ups = uploads(&p.wire);
    assert!(!ups[0].1.is_empty() && ups[0].2.is_empty(), "no JT to a version-1 bridge");
    assert_eq!(p.client.joints(), None);
    // a client without an arm model speaks version 1 from the start
    let mut q = Pair::new(SafetyLimits::default(), with_arm());
    assert!(q.run_until(5.0, |e| matches!(e, RobotEvent::Ready)));
    assert!(q.wire[0].ends_with(" 1") && q.client.protocol_version() == 1);
}

/// A greeted version-2 bridge, enabled, and the id of its next request.
fn greeted_v2() -> (BridgeSim, f64) {
    let mut b = sim(with_arm());
    b.client_connected(0.0);
    for l in ["HELLO 1 2", "ENABLE 2"] {
        b.line_in(l, 0.0);
    }
    while b.poll_transmit(1.0).is_some() {}
    (b, 1.0)
}

fn replies(b: &mut BridgeSim, now_s: f64) -> Vec<BridgeMsg> {
    std::iter::from_fn(|| b.poll_transmit(now_s + 1.0)).map(|l| parse_bridge(&l).unwrap()).collect()
}

/// The upload lines of `traj` with the joints of `joints` (one row per sample).
fn upload_lines(id: u64, traj: &SafeTrajectory, joints: &[Joints]) -> Vec<String> {
    let s = traj.samples();
    let mut out = vec![format!("TRAJ {id} {} {:?} 0.0", s.len(), traj.dt_s())];
    for (k, (p, q)) in s.iter().zip(joints).enumerate() {
        out.push(format!("PT {id} {k} {:?} {:?} {:?} {:?}", p[0], p[1], p[2], p[3]));
        let q: Vec<String> = q.iter().map(|v| format!("{v:?}")).collect();
        out.push(format!("JT {id} {k} {}", q.join(" ")));
    }
    out.push(format!("END {id}"));
    out
}

#[test]
fn the_bridge_refuses_joints_that_miss_their_samples_start_elsewhere_or_do_not_add_up() {
    let traj = pour();
    let good = traj.joints().unwrap().joints_rad.clone();
    let verdict = |joints: &[Joints], drop_last_jt: bool| {
        let (mut b, now) = greeted_v2();
        let mut lines = upload_lines(10, &traj, joints);
        if drop_last_jt {
            lines.remove(lines.len() - 2);
        }
        for l in &lines {
            b.line_in(l, now);
        }
        replies(&mut b, now).into_iter().find(|m| matches!(m, BridgeMsg::Accepted { .. } | BridgeMsg::Rejected { .. }))
    };
    assert!(matches!(verdict(&good, false), Some(BridgeMsg::Accepted { .. })));
    // E1 bent 2° more from sample 100 on: the neck leaves the samples
    let mut bent = good.clone();
    for q in bent.iter_mut().skip(100) {
        q[3] += 2f64.to_radians();
    }
    let Some(BridgeMsg::Rejected { code, text, .. }) = verdict(&bent, false) else { panic!("accepted") };
    assert_eq!(code.to_string(), "LIMIT");
    assert!(text.contains("out of the arm's reach at sample 100"), "{text}");
    // the whole path shifted in S1 by 0.1 rad: not where the arm's joints are
    let shifted: Vec<Joints> = good.iter().map(|q| [q[0] + 0.1, q[1], q[2], q[3], q[4], q[5], q[6]]).collect();
    let Some(BridgeMsg::Rejected { code, text, .. }) = verdict(&shifted, false) else { panic!("accepted") };
    assert_eq!(code.to_string(), "START_POSE");
    assert!(text.contains("joint S1 of the first sample"), "{text}");
    // one JT missing
    let Some(BridgeMsg::Rejected { code, .. }) = verdict(&good, true) else { panic!("accepted") };
    assert_eq!(code.to_string(), "COUNT");
}

#[test]
fn joint_lines_round_trip_exactly_and_bad_ones_are_named() {
    let q: Joints = [0.1, -1.0 / 3.0, 2.5e-7, -3.0, 1e-300, std::f64::consts::PI, -0.0];
    let jt = ClientMsg::Jt { id: RequestId(4), k: 9, joints_rad: q };
    assert_eq!(parse_client(&jt.to_string()).unwrap(), jt);
    let js = BridgeMsg::Joints { id: None, joints_rad: q };
    assert_eq!(js.to_string().split(' ').nth(1), Some("-"));
    let ClientMsg::Jt { joints_rad, .. } = parse_client(&jt.to_string()).unwrap() else { unreachable!() };
    assert!(joints_rad.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(parse_bridge(&js.to_string()).unwrap(), js);
    let e = parse_client("JT 4 9 0 0 nope 0 0 0 0").unwrap_err().to_string();
    assert!(e.contains("q3") && e.contains("nope"), "{e}");
    let e = parse_bridge("JOINTS 4 0 0 0").unwrap_err().to_string();
    assert!(e.contains("JOINTS <id|-> <q1>"), "{e}");
}

#[test]
fn a_jt_index_from_the_far_end_of_u64_is_refused_not_a_crash() {
    let traj = pour();
    let (mut b, now) = greeted_v2();
    let mut lines = upload_lines(10, &traj, &traj.joints().unwrap().joints_rad);
    // the first JT names sample 2^64 − 1
    lines[2] = format!("JT 10 {} 0 0 0 0 0 0 0", u64::MAX);
    for l in &lines {
        b.line_in(l, now);
    }
    let verdict = replies(&mut b, now).into_iter().find(|m| matches!(m, BridgeMsg::Rejected { .. }));
    let Some(BridgeMsg::Rejected { code, .. }) = verdict else { panic!("not refused") };
    assert_eq!(code.to_string(), "COUNT");
}

/// The client's own start check in version 2: the first row of joints must be where the
/// bridge last reported the arm's joints (the same neck pose has many postures).
#[test]
fn the_client_refuses_joints_that_start_away_from_the_arms() {
    let mut p = Pair::new(with_arm(), with_arm());
    assert!(p.run_until(5.0, |e| matches!(e, RobotEvent::Ready)), "{:?}", p.events);
    let mut q = p.client.joints().unwrap();
    q[0] += 0.3;
    let v: Vec<String> = q.iter().map(|x| format!("{x:?}")).collect();
    p.client.line_in(&format!("JOINTS - {}", v.join(" ")), p.now_s);
    let before = p.wire.len();
    p.client.command(&RobotCommand::Upload { id: RequestId(5), motion: Motion::Trial(0), trajectory: pour() }, p.now_s);
    assert!(p.run_until(1.0, |e| matches!(e, RobotEvent::Rejected { .. })), "{:?}", p.events);
    let Some(RobotEvent::Rejected { reason, .. }) = p.events.last() else { unreachable!() };
    assert!(reason.contains("joint S1 of the first sample is -0.3"), "{reason}");
    assert!(p.wire[before..].iter().all(|l| !l.starts_with("TRAJ")), "nothing was sent");
}
