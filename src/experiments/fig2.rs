//! Humanoids 2009 Fig. 2: two linear movements sequenced, second vs third order.
//!
//! Primitive 1 moves from 0 towards 1; before it arrives (at 0.6 s) primitive 2 takes
//! over from its full state and moves towards 0.3. The second-order pair (Pastor-style)
//! keeps position and velocity continuous but its acceleration jumps by `K Δg / τ²`; the
//! third-order (filtered) pair keeps the acceleration continuous as well.

use crate::dmp::{DmpError, DmpParams, DmpState, Order, Segment, Sequenced, sequence};

/// Configuration of the sequencing experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig2Config {
    /// Shared DMP parameters (`order` is overridden per run).
    pub params: DmpParams,
    /// Samples of the first primitive (the join happens after them).
    pub first_steps: usize,
    /// Samples of the second primitive.
    pub second_steps: usize,
    /// Position the first primitive starts from, at rest (default 0).
    pub start: f64,
    /// Goal of the first primitive.
    pub first_goal: f64,
    /// Goal of the second primitive.
    pub second_goal: f64,
}

impl Default for Fig2Config {
    fn default() -> Self {
        Self {
            // Humanoids recommends critical damping D = 2√K for sequencing.
            params: DmpParams { k: 36.0, d: 12.0, tau_s: 1.0, dt_s: 0.01, filter_h: 10.0, ..DmpParams::simulation() },
            first_steps: 60,
            second_steps: 140,
            start: 0.0,
            first_goal: 1.0,
            second_goal: 0.3,
        }
    }
}

/// The joined trajectory of one order.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig2Run {
    /// Order of both primitives.
    pub order: Order,
    /// Both primitives' samples back to back, and the index where the second takes over.
    pub sequenced: Sequenced,
    /// Time of each sample (s).
    pub time_s: Vec<f64>,
}

/// Runs the pair for second and third order.
pub fn run(cfg: &Fig2Config) -> Result<[Fig2Run; 2], DmpError> {
    let one = |order: Order| -> Result<Fig2Run, DmpError> {
        let p = DmpParams { order, ..cfg.params.clone() };
        let first = Segment {
            params: DmpParams { steps: cfg.first_steps, ..p.clone() },
            goal: cfg.first_goal,
            weights: vec![0.0; p.kernels],
        };
        let second = Segment {
            params: DmpParams { steps: cfg.second_steps, ..p.clone() },
            goal: cfg.second_goal,
            weights: vec![0.0; p.kernels],
        };
        let sequenced = sequence(DmpState::at_rest(cfg.start), &first, &second)?;
        let time_s = (0..sequenced.track.len()).map(|i| i as f64 * p.dt_s).collect();
        Ok(Fig2Run { order, sequenced, time_s })
    };
    Ok([one(Order::Second)?, one(Order::Third)?])
}
