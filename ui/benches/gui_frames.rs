//! CPU time per frame of the GUI, headless (egui_kittest without a renderer): the UI pass
//! plus tessellation of everything it draws, for 300 frames of a live session at the
//! demo's pace. The session is the heavy case: the redundant set-up (3-D value function of
//! 2,000 kernels) with 1,000 trials already done, still learning on the runner's thread.
//! Prints p50, p99 and the maximum; `cargo bench -p pourlab-ui --bench gui_frames`.

use std::time::{Duration, Instant};

use eframe::egui;
use egui_kittest::Harness;
use pourlab::learn::schedule::Mode;
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::Session;
use pourlab::session::protocol::{Event, OperatorEvent};
use pourlab::session::sim::{Harness as SimHarness, SimDevices, headless_operator};
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::storage::MemoryStorage;
use pourlab_ui::gui::{DEMO_SPEED, GuiApp};

fn main() {
    let frames: usize = std::env::var("FRAMES").ok().and_then(|f| f.parse().ok()).unwrap_or(300);
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.mode = Mode::Redundant;
    cfg.schedule.epochs = 130;
    cfg.schedule.goal_epochs = 130;
    let t0 = Instant::now();
    let mut h = SimHarness::new(Session::new(cfg).expect("config"), headless_operator());
    h.save_hook = Some(Box::new(|_| Ok(())));
    h.feed(Event::Operator(OperatorEvent::Start)).expect("start");
    h.run_until(|s| s.trials().len() >= 1000);
    // resumed from its file, as `pourlab gui --session FILE` would
    let session = h.session.to_file(h.now_s).restore().expect("the file replays");
    eprintln!("prepared a {}-trial redundant session in {:.1} s", session.trials().len(), t0.elapsed().as_secs_f64());
    let kernels = session.schedule().vfa().map(|v| v.kernel_count()).unwrap_or(0);
    let devices = Box::new(SimDevices::new(session.config()));
    let handle = runner::spawn(
        session,
        devices,
        Box::new(MemoryStorage::default()),
        RunnerOptions { pace: Pace::RealTime { speed: DEMO_SPEED }, start: true },
    )
    .expect("runner");
    let app = GuiApp::live(handle, None, Some(DEMO_SPEED));
    let mut ui = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app);
    // wait for the first view
    while ui.state().view().is_none() {
        ui.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut times = Vec::with_capacity(frames);
    let start_trials = ui.state().view().map(|v| v.progress.trials_done).unwrap_or(0);
    for _ in 0..frames {
        let t = Instant::now();
        ui.step();
        let shapes = ui.output().shapes.clone();
        let ppp = ui.output().pixels_per_point;
        std::hint::black_box(ui.ctx.tessellate(shapes, ppp));
        times.push(t.elapsed().as_secs_f64() * 1e3);
        // a 60 Hz display
        std::thread::sleep(Duration::from_millis(16));
    }
    let end_trials = ui.state().view().map(|v| v.progress.trials_done).unwrap_or(0);
    if let Some(v) = ui.state().view() {
        eprintln!("ended in {:?}; last log: {:?}", v.phase, v.log.last().map(|l| &l.text));
    }
    ui.state_mut().close();
    times.sort_by(f64::total_cmp);
    let pct = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
    println!(
        "gui frame (UI pass + tessellation), {frames} frames, {}-trial session, 3-D value function of {kernels} kernels, \
         {} trials learned meanwhile: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        start_trials,
        end_trials - start_trials,
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
}
