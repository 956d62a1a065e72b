//! Whole sessions over the real protocols: the scale and bridge simulators on ephemeral
//! loopback ports, the MT-SICS driver and the bridge client talking to them, the
//! wall-clock runner and a scripted operator on its channels — as `pourlab sim-hardware`
//! and `pourlab run --scale … --robot …` run them.
//!
//! Every command the session hands the devices and every event they give back is logged
//! with the operator's answers, so the tests can check what happened on the way, not only
//! the end: no trial is lost, every fault is in the record, and the arm is never started
//! while a fault waits for the operator.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pourlab::kinematics::ArmModel;
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::fault::FaultKind;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{
    Action, Answer, Command, Event, OperatorEvent, PromptKind, RobotCommand, RobotEvent, ScaleEvent,
};
use pourlab::session::record::TrialStatus;
use pourlab_hardware::config::HardwareConfig;
use pourlab_hardware::devices::{Devices, HardwareDevices};
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::simulators::{Lab, LabOptions};
use pourlab_hardware::storage::MemoryStorage;

/// Simulated time runs this much faster than the wall clock (the bridge executes a 5 s
/// trajectory in 0.5 s; the session's timers run at the same pace).
const TIME_SCALE: f64 = 10.0;

#[derive(Debug, Clone)]
enum Entry {
    Cmd(Command),
    Ev(Event),
    Op(OperatorEvent),
}

type Log = Arc<Mutex<Vec<Entry>>>;

/// Devices that log what passes through them.
struct Logged {
    inner: HardwareDevices,
    log: Log,
}

impl Devices for Logged {
    fn connect(&mut self, now_s: f64) {
        self.inner.connect(now_s);
    }
    fn execute(&mut self, command: &Command, now_s: f64) {
        self.log.lock().unwrap().push(Entry::Cmd(command.clone()));
        self.inner.execute(command, now_s);
    }
    fn poll_event(&mut self, now_s: f64) -> Option<Event> {
        let e = self.inner.poll_event(now_s)?;
        self.log.lock().unwrap().push(Entry::Ev(e.clone()));
        Some(e)
    }
    fn next_event_s(&self) -> Option<f64> {
        self.inner.next_event_s()
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

fn session_config(epochs: usize) -> SessionConfig {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/sim-robot.ron")).unwrap();
    let mut cfg: SessionConfig = ron::from_str(&text).unwrap();
    cfg.schedule.epochs = epochs;
    cfg.policy = Policy { auto_retry_faults: 0, ..Policy::headless() };
    // the session's timeouts are session time, which runs TIME_SCALE× faster here: scale
    // them up so that they mean the wall time they mean in the lab, as the drivers'
    // watchdogs (wall time) do
    let t = &mut cfg.timeouts;
    for x in [&mut t.tare_s, &mut t.upload_s, &mut t.motion_margin_s, &mut t.reading_s, &mut t.stop_s] {
        *x *= TIME_SCALE;
    }
    cfg
}

struct Run {
    session: Session,
    log: Vec<Entry>,
    saves: usize,
}

/// Runs a session of `epochs` against the simulators with `faults`, answering every fault
/// prompt as an operator would: reset an e-stop, then retry the trial once the arm is back.
fn run(epochs: usize, faults: &str) -> Run {
    run_within(epochs, faults, Duration::from_secs(120))
}

/// [`run`], failing if it takes longer than `limit` (wall time).
fn run_within(epochs: usize, faults: &str, limit: Duration) -> Run {
    run_with(epochs, faults, limit, None)
}

/// [`run_within`], with `arm` in every layer's limits (the session's gate, the hardware
/// config, the bridge simulator): protocol version 2, joints on the wire.
fn run_with(epochs: usize, faults: &str, limit: Duration, arm: Option<ArmModel>) -> Run {
    let mut cfg = session_config(epochs);
    cfg.safety.arm = arm.clone().map(Box::new);
    let mut opts = LabOptions::loopback(cfg.clone());
    opts.limits.arm = arm.clone().map(Box::new);
    // both watchdogs at 2 s against 0.1 s heartbeats (20×: a loaded test machine must not
    // trip them); an injected heartbeat gap lasts 5 s
    opts.faults = format!("{faults},watchdog-s:2,silence-s:5");
    opts.time_scale = TIME_SCALE;
    opts.seed = 7;
    let lab = Lab::start(&opts).expect("simulators start");
    let scale = format!("tcp://{}", lab.scale_addr().unwrap());
    let robot = format!("tcp://{}", lab.robot_addr().unwrap());
    let mut hw = HardwareConfig::default();
    hw.limits.arm = arm.map(Box::new);
    // generous driver timeouts (wall time), well above what the simulators need
    hw.scale.stable_timeout_s = 5.0;
    hw.robot.watchdog_s = 2.0;
    let log: Log = Arc::default();
    let devices = Logged { inner: HardwareDevices::new(&scale, &robot, hw).unwrap(), log: log.clone() };
    let storage = MemoryStorage::default();
    let h = runner::spawn(
        Session::new(cfg).unwrap(),
        Box::new(devices),
        Box::new(storage.clone()),
        RunnerOptions { pace: Pace::RealTime { speed: TIME_SCALE }, start: true },
    )
    .unwrap();
    let t0 = Instant::now();
    let mut rev = 0;
    let mut sent: Vec<(u64, Action)> = Vec::new();
    let mut last: Option<String> = None;
    while !h.is_done() {
        assert!(
            t0.elapsed() < limit,
            "the session did not complete within {limit:?}; last: {}",
            last.as_deref().unwrap_or("no view")
        );
        let Some(s) = h.wait_newer(rev, Duration::from_millis(200)) else { continue };
        rev = s.revision;
        let recent: Vec<String> = s.view.log.iter().rev().take(8).map(|l| l.text.clone()).collect();
        last = Some(format!(
            "{:?}, prompt {:?}, actions {:?}, arm {:?}, log (newest first) {recent:?}",
            s.view.phase, s.view.prompt, s.view.actions, s.view.devices.arm
        ));
        let Some(p) = s.view.prompt.clone() else { continue };
        let (action, event) = match &p.kind {
            PromptKind::Fault { .. } if s.view.actions.contains(&Action::ResetEStop) => {
                (Action::ResetEStop, OperatorEvent::ResetEStop)
            }
            PromptKind::Fault { .. } if s.view.actions.contains(&Action::RetryTrial) => {
                (Action::RetryTrial, p.answer(Answer::RetryTrial))
            }
            PromptKind::Fault { .. } => continue, // e.g. waiting for the arm to reconnect
            PromptKind::PrepareTrial { .. } => (Action::BottleRefilled, p.answer(Answer::BottleRefilled)),
            PromptKind::DecideReading { .. } => (Action::RejectReading, p.answer(Answer::RejectReading)),
            PromptKind::ConfirmReading { .. } => (Action::RejectReading, p.answer(Answer::RejectReading)),
        };
        if sent.contains(&(p.id.0, action)) {
            continue;
        }
        sent.push((p.id.0, action));
        log.lock().unwrap().push(Entry::Op(event.clone()));
        h.send(event);
    }
    let session = h.join().unwrap();
    lab.stop();
    let saves = storage.files.lock().unwrap().len();
    let log = log.lock().unwrap().clone();
    Run { session, log, saves }
}

fn all_faults(s: &Session) -> Vec<FaultKind> {
    let mut v: Vec<FaultKind> = s.session_faults().iter().map(|f| f.kind).collect();
    for t in s.trials().iter().chain(s.interrupted()) {
        v.extend(t.faults.iter().map(|f| f.kind));
    }
    v
}

/// No `Upload` or `Start` reaches the arm between a fault the session took and the
/// operator's answer that clears it. A fault reply naming a request the session no longer
/// waits for (its link dropped since) is stale, as the session treats it.
fn nothing_moves_while_faulted(log: &[Entry]) {
    let mut faulted = None;
    let mut in_flight = None;
    for (i, e) in log.iter().enumerate() {
        match e {
            Entry::Ev(Event::Robot(RobotEvent::Fault { id: Some(id), .. })) if in_flight != Some(*id) => {}
            Entry::Ev(Event::Robot(RobotEvent::EStop | RobotEvent::Disconnected { .. } | RobotEvent::Fault { .. }))
            | Entry::Ev(Event::Scale(ScaleEvent::Disconnected { .. })) => {
                faulted = Some(i);
                if matches!(e, Entry::Ev(Event::Robot(RobotEvent::Disconnected { .. }))) {
                    in_flight = None;
                }
            }
            Entry::Op(OperatorEvent::Answer { answer: Answer::RetryTrial, .. }) => faulted = None,
            Entry::Cmd(Command::Robot(c)) => {
                let (RobotCommand::Upload { id, .. }
                | RobotCommand::Start { id, .. }
                | RobotCommand::Stop { id }
                | RobotCommand::EStop { id }
                | RobotCommand::Reset { id }) = c;
                in_flight = Some(*id);
                if let (Some(f), RobotCommand::Upload { .. } | RobotCommand::Start { .. }) = (faulted, c) {
                    let around: Vec<String> = log[f.saturating_sub(3)..=i]
                        .iter()
                        .map(|e| format!("{e:?}").chars().take(160).collect())
                        .collect();
                    panic!("motion command at log entry {i} while the fault at {f} waits:\n{}", around.join("\n"));
                }
            }
            _ => {}
        }
    }
}

fn trials_complete(s: &Session, n: usize) {
    assert_eq!(s.state(), State::Finished);
    let idx: Vec<usize> = s.trials().iter().map(|t| t.index).collect();
    assert_eq!(idx, (0..n).collect::<Vec<_>>(), "every trial once, in order");
    for t in s.trials() {
        assert!(matches!(t.status, TrialStatus::Accepted | TrialStatus::Rejected), "trial {}: {:?}", t.index, t.status);
    }
}

/// A short session through the real drivers: every trial poured into the simulated glass
/// and weighed over MT-SICS, every upload re-checked by the client and the bridge.
#[test]
fn a_session_over_the_real_protocols_completes() {
    let r = run(1, "false-zero=0");
    trials_complete(&r.session, 8);
    assert_eq!(r.saves, 9, "a save before the first motion and after every trial");
    assert!(all_faults(&r.session).is_empty(), "{:?}", all_faults(&r.session));
    let accepted: Vec<f64> = r.session.trials().iter().filter_map(|t| t.accepted_g).collect();
    assert_eq!(accepted.len(), 8);
    assert!(accepted.iter().any(|g| *g > 20.0), "the pour reached the scale: {accepted:?}");
    // the readings came over the wire with the request ids the session sent
    let reads = r.log.iter().filter(|e| matches!(e, Entry::Ev(Event::Scale(ScaleEvent::Reading { .. })))).count();
    assert!(reads >= 8, "{reads} readings");
    nothing_moves_while_faulted(&r.log);
}

/// The same with faults: false zeros, a disconnect in the middle of an upload, an e-stop
/// in the middle of a trajectory, and a heartbeat gap that trips the watchdog. The session
/// completes after the operator's answers, every fault is in the record, no trial is lost,
/// and nothing moves while a fault is active.
/// The same with the PA-10 model in every layer: the client speaks version 2 and every
/// trial's upload carries the joint path the session's gate checked (the wire itself is
/// read in `tests/joint_mode.rs`).
#[test]
fn a_session_with_the_joint_gate_over_the_real_protocols_completes() {
    let r = run_with(1, "false-zero=0", Duration::from_secs(120), Some(ArmModel::pa10()));
    trials_complete(&r.session, 8);
    assert!(all_faults(&r.session).is_empty(), "{:?}", all_faults(&r.session));
    let refused = r.log.iter().filter(|e| matches!(e, Entry::Ev(Event::Robot(RobotEvent::Rejected { .. })))).count();
    assert_eq!(refused, 0, "neither the client nor the bridge refused a joint path");
    let uploads: Vec<&Command> = r
        .log
        .iter()
        .filter_map(
            |e| if let Entry::Cmd(c @ Command::Robot(RobotCommand::Upload { .. })) = e { Some(c) } else { None },
        )
        .collect();
    assert!(uploads.len() >= 8);
    for c in uploads {
        let Command::Robot(RobotCommand::Upload { trajectory, .. }) = c else { unreachable!() };
        assert_eq!(trajectory.joints().map(|p| p.joints_rad.len()), Some(trajectory.samples().len()));
    }
    nothing_moves_while_faulted(&r.log);
}

/// Faults mid-motion with the joint gate: the arm halts between samples, reports its
/// joints, and the move back to the start (gated with joints, checked by the client against
/// the joints the bridge reported, and by the bridge) runs; the session completes.
#[test]
fn faults_with_the_joint_gate_stop_halfway_and_the_joint_checked_move_back_runs() {
    let r = run_with(1, "false-zero=0,robot.servo-alarm@2,estop@4", Duration::from_secs(120), Some(ArmModel::pa10()));
    trials_complete(&r.session, 8);
    let faults = all_faults(&r.session);
    assert!(faults.contains(&FaultKind::RobotFault) && faults.contains(&FaultKind::EStop), "{faults:?}");
    let refused: Vec<String> = r
        .log
        .iter()
        .filter_map(|e| match e {
            Entry::Ev(Event::Robot(RobotEvent::Rejected { reason, .. })) => Some(reason.clone()),
            _ => None,
        })
        .collect();
    assert!(refused.is_empty(), "{refused:?}");
    nothing_moves_while_faulted(&r.log);
}

#[test]
fn faults_over_the_real_protocols_are_recorded_and_the_session_completes() {
    let r = run(1, "false-zero=0.3,robot.disconnect-upload@3,estop@4,watchdog@7");
    trials_complete(&r.session, 8);
    let faults = all_faults(&r.session);
    for kind in [FaultKind::RobotDisconnected, FaultKind::EStop, FaultKind::Watchdog] {
        assert!(faults.contains(&kind), "{kind} missing from the record: {faults:?}");
    }
    let zeros = r.session.trials().iter().flat_map(|t| &t.readings).filter(|x| x.grams == Some(0.0)).count();
    assert!(zeros >= 1, "false zeros reached the session");
    let in_trials: Vec<FaultKind> = r.session.trials().iter().flat_map(|t| t.faults.iter().map(|f| f.kind)).collect();
    assert!(in_trials.contains(&FaultKind::EStop), "the e-stop is recorded with its trial: {in_trials:?}");
    nothing_moves_while_faulted(&r.log);
    // the arm reconnected after the drop and after the watchdog
    let connects = r.log.iter().filter(|e| matches!(e, Entry::Ev(Event::Robot(RobotEvent::Connected { .. })))).count();
    assert!(connects >= 3, "{connects} connects");
    // ... and the session's record says so, for the file
    let robot: Vec<bool> = r
        .session
        .connections()
        .iter()
        .filter(|c| c.device == pourlab::session::record::DeviceKind::Robot)
        .map(|c| c.connected)
        .collect();
    assert!(robot.iter().filter(|c| !**c).count() >= 2, "losses recorded: {robot:?}");
    assert!(robot.iter().filter(|c| **c).count() >= 3, "reconnects recorded: {robot:?}");
}

/// Uploads the bridge refused because the session moved before the bridge was ready again.
fn refused_while_holding(log: &[Entry]) -> usize {
    log.iter()
        .filter(|e| {
            matches!(e, Entry::Ev(Event::Robot(RobotEvent::Rejected { reason, .. })) if reason.contains("holding after a fault"))
        })
        .count()
}

fn fault_stops(log: &[Entry]) -> usize {
    log.iter().filter(|e| matches!(e, Entry::Ev(Event::Robot(RobotEvent::Fault { .. })))).count()
}

/// Arm faults at every kind and a high rate: every retry waits for the bridge's READY, so
/// no upload is refused for "holding after a fault", and no trial is lost.
#[test]
fn arm_faults_are_retried_only_once_the_bridge_is_ready() {
    let r = run(2, "servo-alarm=0.2,limit-switch=0.1,tracking-error=0.1,deadman=0.05,false-zero=0.1");
    trials_complete(&r.session, 16);
    assert!(fault_stops(&r.log) >= 3, "the faults fired: {}", fault_stops(&r.log));
    assert_eq!(refused_while_holding(&r.log), 0, "an upload reached a bridge that still held its fault");
    nothing_moves_while_faulted(&r.log);
}

/// The soak of the README ("Real devices"): 13 epochs (104 trials) with heavy arm faults,
/// the operator retrying after every stop. Prints the figures. About 3 minutes:
/// `cargo test --release -p pourlab-hardware --test hardware_session soak -- --ignored --nocapture`.
#[test]
#[ignore = "a 3-minute soak; run by hand for the README's figures"]
fn soak_104_trials_with_heavy_arm_faults() {
    let t0 = std::time::Instant::now();
    let r = run_within(
        13,
        "servo-alarm=0.2,limit-switch=0.1,tracking-error=0.1,deadman=0.05,false-zero=0.1,estop=0.02",
        Duration::from_secs(1200),
    );
    trials_complete(&r.session, 104);
    let refused = refused_while_holding(&r.log);
    let stops = fault_stops(&r.log);
    println!(
        "soak: {} trials, {stops} fault stops, {} faults recorded, {refused} uploads refused for holding after a fault, \
         0 lost trials, {:.0} s",
        r.session.trials().len(),
        all_faults(&r.session).len(),
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(refused, 0);
    nothing_moves_while_faulted(&r.log);
}
