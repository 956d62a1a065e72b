//! The tool's own time from an accepted reading to the next trajectory handed to the
//! devices (target ≤ 50 ms; the robot's motion takes 5 s): record the trial, update the
//! learners, save the file atomically to disk, plan the next trial (tilt check and safety
//! gate), plan and gate the move back to the start pose, hand it to the devices.

use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Event, OperatorEvent, ReadMode, ScaleEvent};
use pourlab::session::sim::{Harness, SimDevices, headless_operator};
use pourlab_hardware::runner::{Pace, RunnerOptions, ViewSlot, Worker};
use pourlab_hardware::storage::FileStorage;

fn reading_to_upload(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 9;
    cfg.sim.false_zero_one_in = 0;
    // a session waiting for the reading of trial 30 (epoch 4, learners warmed up)
    let mut h = Harness::new(Session::new(cfg).expect("config"), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).expect("start");
    assert!(h.run_until(|s| s.trials().len() == 30 && s.state() == State::Reading));
    let waiting = h.session.clone();
    let id = waiting.scale_request().expect("a reading is requested");
    let path = dir.path().join("bench.ron");
    let mut group = c.benchmark_group("runner");
    group.sample_size(30);
    group.bench_function("accepted_reading_to_next_upload_with_fsync", |b| {
        b.iter_batched(
            || {
                let (_tx, rx) = std::sync::mpsc::channel();
                let devices = Box::new(SimDevices::new(waiting.config()));
                let opts = RunnerOptions { pace: Pace::AsFastAsPossible, start: false };
                Worker::new(
                    waiting.clone(),
                    devices,
                    Box::new(FileStorage::new(&path)),
                    opts,
                    rx,
                    Arc::new(ViewSlot::default()),
                )
            },
            |mut w| {
                w.deliver(Event::Scale(ScaleEvent::Reading { id, grams: 150.0, stable: true, mode: ReadMode::Stable }));
                assert_eq!(w.session().state(), State::Returning, "the next trajectory went out");
                w
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, reading_to_upload);
criterion_main!(benches);
