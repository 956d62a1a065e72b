//! Random event sequences, in any order, never panic, and never make the session command
//! motion while a fault is active or a reading is pending.

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::{Command, Event, OperatorEvent, RobotEvent, ScaleEvent, Session, State};
use proptest::prelude::*;

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        Just(Event::Operator(OperatorEvent::Start)),
        Just(Event::Operator(OperatorEvent::Pause)),
        Just(Event::Operator(OperatorEvent::Resume)),
        Just(Event::Operator(OperatorEvent::Abort)),
        Just(Event::Operator(OperatorEvent::BottleRefilled)),
        Just(Event::Operator(OperatorEvent::AcceptReading)),
        Just(Event::Operator(OperatorEvent::RejectReading)),
        Just(Event::Operator(OperatorEvent::RetryReading)),
        prop_oneof![Just(f64::NAN), Just(-1.0), 0.0..300.0f64]
            .prop_map(|g| Event::Operator(OperatorEvent::EnterReading { grams: g })),
        Just(Event::Operator(OperatorEvent::SkipTrial)),
        Just(Event::Operator(OperatorEvent::RetryTrial)),
        Just(Event::Robot(RobotEvent::Accepted)),
        Just(Event::Robot(RobotEvent::Rejected { reason: "limits".into() })),
        Just(Event::Robot(RobotEvent::Done)),
        Just(Event::Robot(RobotEvent::Fault { message: "servo".into() })),
        Just(Event::Robot(RobotEvent::EStop)),
        Just(Event::Robot(RobotEvent::Disconnected)),
        Just(Event::Scale(ScaleEvent::Tared)),
        prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -50.0..400.0f64].prop_flat_map(
            |g| any::<bool>().prop_map(move |s| Event::Scale(ScaleEvent::Reading { grams: g, stable: s }))
        ),
        Just(Event::Scale(ScaleEvent::Error { message: "ES".into() })),
        Just(Event::Scale(ScaleEvent::Timeout)),
        Just(Event::Deadline),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]
    #[test]
    fn random_events_never_panic_nor_move_while_faulted_or_reading(
        events in proptest::collection::vec((event(), 0.0..20.0f64), 1..200),
        headless in any::<bool>(),
    ) {
        let mut cfg = SessionConfig::default();
        cfg.schedule.epochs = 2;
        if headless {
            cfg.policy = Policy::headless();
        }
        let mut s = Session::new(cfg).unwrap();
        let mut now = 0.0;
        let mut fault_active = false;
        for (e, dt) in events {
            now += dt;
            let before = s.state();
            let _ = s.handle(e.clone(), now);
            while let Some(c) = s.poll_command() {
                if matches!(c, Command::SendTrajectory { .. } | Command::StartMotion { .. }) {
                    prop_assert!(
                        !matches!(before, State::Faulted | State::Reading | State::Deciding | State::Finished),
                        "{c:?} after {e:?} in {before:?}"
                    );
                    prop_assert!(!fault_active || matches!(e, Event::Operator(OperatorEvent::RetryTrial)));
                }
                if matches!(c, Command::StartMotion { .. }) {
                    prop_assert_eq!(&e, &Event::Robot(RobotEvent::Accepted));
                    prop_assert_eq!(before, State::Uploading);
                }
            }
            fault_active = s.state() == State::Faulted;
            prop_assert!(s.schedule().weights().iter().flatten().all(|w| w.is_finite()));
        }
    }
}
