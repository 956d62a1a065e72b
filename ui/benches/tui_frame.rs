//! Render time of one full TUI frame at 160×48 into ratatui's `TestBackend` (layout, every
//! widget, the canvas of the value field and the side view), from the shipped example
//! session; `cargo bench -p pourlab-ui --bench tui_frame`. Target ≤ 2 ms.

use criterion::{Criterion, criterion_group, criterion_main};
use pourlab::session::file::SessionFile;
use pourlab_ui::front::{Front, Replay};
use pourlab_ui::tui::TuiApp;
use ratatui::Terminal;
use ratatui::backend::TestBackend;

fn frame(c: &mut Criterion) {
    let file = SessionFile::from_ron(include_str!("../../sessions/example-session.ron")).expect("example");
    let mut r = Replay::new(file, "example".into()).expect("replays");
    r.seek(24);
    let app = TuiApp::new(Front::replay(r));
    let mut t = Terminal::new(TestBackend::new(160, 48)).expect("terminal");
    c.bench_function("tui_full_frame_160x48", |b| {
        b.iter(|| {
            t.draw(|f| app.draw(f)).expect("draw");
        })
    });
}

criterion_group!(benches, frame);
criterion_main!(benches);
