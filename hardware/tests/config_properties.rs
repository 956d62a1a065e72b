//! Random hardware and session configs — values in range, at the edges, absurd (1e19,
//! 1e300, negative, NaN, ∞) — never panic a device thread and never hang the runner:
//! either validation refuses them naming a field, or the clients and the runner start,
//! work against nothing, and stop within a bounded time.

use std::sync::mpsc;
use std::time::Duration;

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::Session;
use pourlab::session::sim::SimDevices;
use pourlab_hardware::config::HardwareConfig;
use pourlab_hardware::link::Endpoint;
use pourlab_hardware::robot::RobotClient;
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::scale::ScaleClient;
use pourlab_hardware::storage::MemoryStorage;
use proptest::prelude::*;

/// An absurd value for a duration.
fn absurd() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(-1.0), Just(1e19), Just(1e300), Just(f64::NAN), Just(f64::INFINITY), Just(1e-9)]
}

/// `n` durations in `[lo, hi]`, and in half of the cases one of them replaced by an
/// absurd value (so that both the refusal and the run are exercised).
fn durations(n: usize, lo: f64, hi: f64) -> impl Strategy<Value = Vec<f64>> {
    (proptest::collection::vec(lo..hi, n), proptest::option::of((0..n, absurd()))).prop_map(|(mut v, bad)| {
        if let Some((k, x)) = bad {
            v[k] = x;
        }
        v
    })
}

/// Runs `f` on a thread and fails if it does not return within `limit`.
fn within(limit: Duration, what: &str, f: impl FnOnce() + Send + 'static) {
    let (tx, rx) = mpsc::channel();
    let t = std::thread::spawn(move || {
        f();
        let _ = tx.send(());
    });
    match rx.recv_timeout(limit) {
        Ok(()) => t.join().expect("no panic"),
        Err(_) => panic!("{what} did not return within {limit:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// A hardware config either fails validation naming a field, or its clients start
    /// against nothing listening and stop promptly when dropped.
    #[test]
    fn random_hardware_configs_are_refused_or_run_and_stop(
        robot in durations(6, 0.05, 3.0),
        scale in durations(7, 0.005, 0.9),
    ) {
        let mut hw = HardwareConfig::default();
        // the watchdog must outlast two heartbeats and the connect deadline one attempt:
        // keep those relations in the plausible values (an absurd value still breaks them)
        let robot = {
            let mut r = robot;
            r[1] = r[1].max(2.0 * r[0]);
            r[5] = r[5].max(r[3]);
            r
        };
        let r = &mut hw.robot;
        (r.heartbeat_interval_s, r.watchdog_s, r.reply_timeout_s) = (robot[0], robot[1], robot[2]);
        (r.connect_timeout_s, r.reconnect_interval_s, r.connect_deadline_s) = (robot[3], robot[4], robot[5]);
        let s = &mut hw.scale;
        (s.stable_timeout_s, s.immediate_timeout_s, s.tare_timeout_s, s.identify_timeout_s) =
            (scale[0], scale[1], scale[2], scale[3]);
        (s.resync_timeout_s, s.reconnect_interval_s, s.poll_read_timeout_s) = (scale[4], scale[5], scale[6]);
        match hw.validate("random.ron") {
            Err(e) => {
                let text = e.to_string();
                prop_assert!(text.contains("random.ron") && text.contains('`'), "the error names a field: {text}");
            }
            Ok(()) => {
                // port 1 on loopback: nothing listens there
                let hw2 = hw.clone();
                within(Duration::from_secs(20), "starting and dropping the robot client", move || {
                    let c = RobotClient::spawn("127.0.0.1:1".into(), hw2.limits.clone(), hw2.robot.clone());
                    std::thread::sleep(Duration::from_millis(30));
                    let _ = c.try_event();
                    drop(c);
                });
                let settings = hw.scale;
                within(Duration::from_secs(20), "starting and dropping the scale client", move || {
                    let endpoint: Endpoint = "tcp://127.0.0.1:1".parse().expect("endpoint");
                    let c = ScaleClient::spawn(endpoint, settings);
                    std::thread::sleep(Duration::from_millis(30));
                    let _ = c.try_event();
                    drop(c);
                });
            }
        }
    }

    /// A session config either fails validation naming a field, or a whole headless
    /// session runs on the simulated devices as fast as possible and ends.
    #[test]
    fn random_session_timeouts_are_refused_or_run_to_the_end(
        t in durations(7, 0.05, 20.0),
    ) {
        let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
        cfg.schedule.epochs = 1;
        let x = &mut cfg.timeouts;
        (x.tare_s, x.upload_s, x.motion_margin_s, x.reading_s, x.stop_s, x.arm_ready_s) = (t[0], t[1], t[2], t[3], t[4], t[5]);
        cfg.scale.settle_s = t[6];
        match Session::new(cfg.clone()) {
            Err(e) => prop_assert!(e.to_string().contains('`'), "the error names a field: {e}"),
            Ok(session) => {
                within(Duration::from_secs(60), "a headless session on simulated devices", move || {
                    let h = runner::spawn(
                        session,
                        Box::new(SimDevices::new(&cfg)),
                        Box::new(MemoryStorage::default()),
                        RunnerOptions { pace: Pace::AsFastAsPossible, start: true },
                    )
                    .expect("runner starts");
                    // as `pourlab run --auto-accept` does: a prompt for a person ends the run
                    let mut rev = 0;
                    while !h.is_done() {
                        let Some(snap) = h.wait_newer(rev, Duration::from_millis(100)) else { continue };
                        rev = snap.revision;
                        if snap.view.prompt.is_some() {
                            break;
                        }
                    }
                    let s = h.shutdown().expect("runner ends");
                    assert!(s.state().is_terminal(), "{:?}", s.state());
                });
            }
        }
    }
}
