//! The two-phase trial of Humanoids 2009 (approach, then the fixed pour from the
//! approach's full state): exact hand-over, acceleration jump at the join.

use pourlab::dmp::{self, Basis, DmpParams, DmpState, Order, Segment, Track};
use pourlab::lfd::FitMethod;
use pourlab::two_phase::{PourMovement, TwoPhase, TwoPhaseError};

fn params(order: Order, steps: usize) -> DmpParams {
    DmpParams { k: 36.0, d: 12.0, tau_s: 1.0, dt_s: 1.0 / 60.0, steps, order, ..DmpParams::simulation() }
}

fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

/// A pour-like demonstration: the wrist shifts 1.5 cm and drops 1 cm, the tilt goes to
/// 2.3 rad.
fn pour(order: Order) -> PourMovement {
    let p = params(order, 240);
    let t: Vec<f64> = (0..p.steps).map(|i| i as f64 * p.dt_s).collect();
    let y: Vec<f64> = t.iter().map(|t| -0.18 + 0.015 * min_jerk(t / 2.5)).collect();
    let z: Vec<f64> = t.iter().map(|t| 0.05 - 0.01 * min_jerk(t / 2.5)).collect();
    let phi: Vec<f64> = t.iter().map(|t| 2.3 * min_jerk((t - 0.3) / 3.0)).collect();
    PourMovement::fit(&p, &[("y", &y), ("z", &z), ("phi", &phi)], FitMethod::LeastSquares).unwrap()
}

fn trial(order: Order, join_steps: usize) -> TwoPhase {
    TwoPhase { approach: params(order, 2), join_steps, pour: pour(order) }
}

fn start() -> Vec<DmpState> {
    vec![DmpState::at_rest(-0.10), DmpState::at_rest(0.10), DmpState::at_rest(0.0)]
}

const GOAL: [f64; 3] = [-0.17, 0.04, 0.0];

#[test]
fn the_pour_starts_from_the_exact_full_state_of_the_approach_at_the_join() {
    for order in [Order::Second, Order::Third] {
        let tp = trial(order, 48);
        let out = tp.run(&start(), &GOAL).unwrap();
        assert_eq!(out.join, 48);
        let approach = DmpParams { steps: 48, ..tp.approach.clone() };
        for (i, j) in out.joins.iter().enumerate() {
            // the approach alone, integrated independently, ends in the state handed over
            let mut tr = Track::default();
            let end = dmp::integrate(&approach, start()[i], GOAL[i], &[0.0; 48], &mut tr).unwrap();
            assert_eq!(j.end_of_approach, end, "{order:?} dof {i}");
            assert_eq!(j.start_of_pour, end, "{order:?} dof {i}");
            // the join did not happen at rest: the approach is still moving
            if i < 2 {
                assert!(end.v.abs() > 1e-3, "{order:?} dof {i}: approach already at rest ({end:?})");
            }
            // the pour alone from that state reproduces the tail bit for bit
            let basis = Basis::new(&tp.pour.params).unwrap();
            let mut f = vec![0.0; basis.steps()];
            basis.forcing_into(&tp.pour.dofs[i].weights, &mut f).unwrap();
            let mut tail = Track::default();
            dmp::integrate(&tp.pour.params, end, j.pour_goal, &f, &mut tail).unwrap();
            let whole = &out.tracks[i];
            assert_eq!(&whole.position[..48], &tr.position[..]);
            assert_eq!(&whole.position[48..], &tail.position[..]);
            assert_eq!(&whole.velocity[48..], &tail.velocity[..]);
            assert_eq!(&whole.acceleration[48..], &tail.acceleration[..]);
            assert_eq!(j.pour_goal, GOAL[i] + tp.pour.dofs[i].displacement);
            // position and velocity continuous across the join
            let dt = tp.approach.dt_s;
            assert!((whole.position[48] - whole.position[47] - dt * whole.velocity[47]).abs() < 1e-3);
            assert!((whole.velocity[48] - whole.velocity[47]).abs() < 0.05, "{order:?} dof {i}");
        }
    }
}

#[test]
fn the_join_is_the_same_sequencing_as_fig2() {
    // with a still pour (zero weights) the trial is `dmp::sequence` of two plain segments
    for order in [Order::Second, Order::Third] {
        let mut tp = trial(order, 60);
        for d in &mut tp.pour.dofs {
            d.weights.iter_mut().for_each(|w| *w = 0.0);
        }
        let out = tp.run(&start(), &GOAL).unwrap();
        for (i, &goal) in GOAL.iter().enumerate() {
            let first =
                Segment { params: DmpParams { steps: 60, ..tp.approach.clone() }, goal, weights: vec![0.0; 15] };
            let second = Segment {
                params: tp.pour.params.clone(),
                goal: goal + tp.pour.dofs[i].displacement,
                weights: vec![0.0; 15],
            };
            let s = dmp::sequence(start()[i], &first, &second).unwrap();
            assert_eq!(s.join, out.join);
            assert_eq!(s.track, out.tracks[i], "{order:?} dof {i}");
        }
    }
}

#[test]
fn third_order_joins_have_no_acceleration_jump() {
    for join in [30, 48, 90] {
        let tp = trial(Order::Third, join);
        let out = tp.run(&start(), &GOAL).unwrap();
        for (i, jump) in out.acceleration_jumps().iter().enumerate() {
            assert_eq!(*jump, 0.0, "join {join} dof {i}");
            assert_eq!(tp.analytical_jump(i), Some(0.0));
            // the sampled acceleration changes across the join no more than an ordinary step
            let a = &out.tracks[i].acceleration;
            let at_join = (a[join] - a[join - 1]).abs();
            let ordinary = a.windows(2).enumerate().filter(|(k, _)| k + 1 != join).map(|(_, w)| (w[1] - w[0]).abs());
            let ordinary = ordinary.fold(0.0, f64::max);
            assert!(at_join <= 1.0 * ordinary + 1e-12, "join {join} dof {i}: {at_join} vs {ordinary}");
        }
    }
}

#[test]
fn second_order_joins_have_the_analytical_acceleration_jump() {
    for join in [30, 48, 90] {
        let tp = trial(Order::Second, join);
        let out = tp.run(&start(), &GOAL).unwrap();
        let p = &tp.pour.params;
        let basis = Basis::new(p).unwrap();
        for (i, jump) in out.acceleration_jumps().iter().enumerate() {
            let dof = &tp.pour.dofs[i];
            let f0: f64 = basis.activation(0).iter().zip(&dof.weights).map(|(a, w)| a * w).sum();
            let expected = (p.k * dof.displacement + f0) / (p.tau_s * p.tau_s);
            assert!(
                (jump - expected).abs() <= 1e-9 * expected.abs().max(1.0),
                "join {join} dof {i}: {jump} vs {expected}"
            );
            assert_eq!(tp.analytical_jump(i).map(|a| (a - expected).abs() < 1e-12), Some(true));
            // and the sampled track shows it (plus one ordinary step)
            let a = &out.tracks[i].acceleration;
            let sampled = a[join] - a[join - 1];
            let ordinary = a.windows(2).enumerate().filter(|(k, _)| k + 1 != join).map(|(_, w)| (w[1] - w[0]).abs());
            let ordinary = ordinary.fold(0.0, f64::max);
            assert!((sampled - jump).abs() <= ordinary + 1e-9, "join {join} dof {i}: sampled {sampled}, jump {jump}");
        }
        assert!(out.largest_acceleration_jump() > 0.0);
    }
    // A fitted pour that starts at rest has f(1) ≈ −K Δg: the forcing cancels the goal
    // change and only the fit's residual is left. A plain (zero-weight) second phase
    // shows the full jump K Δg / τ² of Humanoids Fig. 2.
    let mut tp = trial(Order::Second, 48);
    for d in &mut tp.pour.dofs {
        d.weights.iter_mut().for_each(|w| *w = 0.0);
    }
    let out = tp.run(&start(), &GOAL).unwrap();
    for (i, jump) in out.acceleration_jumps().iter().enumerate() {
        let expected = 36.0 * tp.pour.dofs[i].displacement;
        assert!((jump - expected).abs() < 1e-9, "dof {i}: {jump} vs {expected}");
        assert!(expected.abs() > 0.3, "dof {i}");
    }
}

#[test]
fn mismatched_phases_are_refused() {
    let mut tp = trial(Order::Third, 48);
    tp.approach.order = Order::Second;
    assert!(matches!(tp.run(&start(), &GOAL), Err(TwoPhaseError::Mismatch { what: "order", .. })));
    let mut tp = trial(Order::Third, 48);
    tp.approach.tau_s = 2.0;
    assert!(matches!(tp.run(&start(), &GOAL), Err(TwoPhaseError::Mismatch { what: "tau_s", .. })));
    let tp = trial(Order::Third, 48);
    assert!(matches!(tp.run(&start()[..2], &GOAL), Err(TwoPhaseError::Length { .. })));
    assert!(tp.run(&start(), &[0.0, f64::NAN, 0.0]).is_err());
    let tp = trial(Order::Third, 1);
    assert!(tp.run(&start(), &GOAL).is_err());
}
