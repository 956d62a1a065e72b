//! The shipped pouring demonstration (`sessions/demo-pour.csv`, synthetic — see
//! `examples/make_demo_pour.rs`) fitted third order with global regression reproduces the
//! recorded pour, also when rolled out as the second phase of the two-phase trial.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::dmp::{DmpState, Order};
use pourlab::experiments::hoap3::{UniformDemo, phase_params, pour_movement};
use pourlab::lfd;
use pourlab::two_phase::TwoPhase;

fn read_demo() -> (Vec<f64>, Vec<(String, Vec<f64>)>) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/sessions/demo-pour.csv");
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    assert_eq!(names, ["t", "y", "z", "phi"]);
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let cols = (1..4).map(|c| (names[c].clone(), rows.iter().map(|r| r[c]).collect())).collect();
    (t, cols)
}

fn uniform() -> UniformDemo {
    let (t, cols) = read_demo();
    let n = t.len();
    let mut dt_s = 0.0;
    let columns = cols
        .into_iter()
        .map(|(name, v)| {
            let (dt, v) = lfd::resample_uniform(&t, &v, n).unwrap();
            dt_s = dt;
            (name, v)
        })
        .collect();
    UniformDemo { dt_s, columns }
}

#[test]
fn the_demonstration_is_a_pour() {
    let (t, cols) = read_demo();
    assert!((t[t.len() - 1] - 4.0).abs() < 1e-9 && t.len() > 200);
    let phi = &cols[2].1;
    assert!(phi[0] == 0.0 && (phi[phi.len() - 1] - 2.3).abs() < 1e-9);
    assert!(phi.windows(2).all(|w| w[1] >= w[0]), "the tilt only increases");
}

#[test]
fn the_fitted_pour_rolled_out_reproduces_the_recording_within_its_rms() {
    let demo = uniform();
    for order in [Order::Third, Order::Second] {
        let pour = pour_movement(&demo, order).unwrap();
        assert_eq!(pour.dofs.iter().map(|d| d.name.as_str()).collect::<Vec<_>>(), ["x", "y", "z", "phi"]);
        for d in &pour.dofs[1..] {
            let bound = if d.name == "phi" { 0.01 } else { 5e-4 };
            assert!(d.rms_error < bound, "{order:?} {}: fit RMS {}", d.name, d.rms_error);
        }
        // as the second phase: an approach that is already at the pour's start (at rest)
        let n = demo.columns[0].1.len();
        let tp = TwoPhase { approach: phase_params(order, demo.dt_s, 2), join_steps: 30, pour: pour.clone() };
        let start: Vec<f64> = [0.15].into_iter().chain(demo.columns.iter().map(|(_, v)| v[0])).collect();
        let states: Vec<DmpState> = start.iter().map(|p| DmpState::at_rest(*p)).collect();
        let out = tp.run(&states, &start).unwrap();
        for (i, d) in pour.dofs.iter().enumerate().skip(1) {
            let recorded = &demo.columns[i - 1].1;
            let rolled = &out.tracks[i].position[30..];
            assert_eq!(rolled.len(), n);
            let rms = lfd::rms(rolled, recorded);
            println!("{order:?} {}: fit RMS {:.2e}, two-phase roll-out RMS {rms:.2e}", d.name, d.rms_error);
            // the fit starts from the demonstration's own (numerically differentiated,
            // near-zero) start velocity; from rest the roll-out differs by far less than
            // the fit's own error
            assert!(
                rms <= 1.05 * d.rms_error + 1e-5,
                "{order:?} {}: roll-out RMS {rms} vs fit RMS {}",
                d.name,
                d.rms_error
            );
            // the approach held still
            assert!(out.tracks[i].position[..30].iter().all(|p| *p == start[i]));
        }
        // x holds still through the pour
        assert!(out.tracks[0].position.iter().all(|p| *p == 0.15));
    }
}
