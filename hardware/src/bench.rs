//! The simulated lab bench the device simulators share: a glass on the scale and what the
//! simulated pour has put in it.
//!
//! The bridge simulator adds liquid as the arm pours (the pouring model's per-step
//! amounts, in real time); the scale simulator weighs the glass and its contents. The
//! operator empties the glass and refills the bottle before every trial; the simulators
//! model that as "a tare empties the glass" (the session tares right after the operator
//! said the bottle is refilled), as the core's in-process simulator does.

use std::sync::{Arc, Mutex};

use pourlab::session::sim::SIM_GLASS_G;

/// What is on the simulated scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchState {
    /// The empty glass (g).
    pub glass_g: f64,
    /// Liquid in the glass (g).
    pub liquid_g: f64,
}

impl BenchState {
    /// Glass and liquid (g): what the load cell feels.
    pub fn gross_g(&self) -> f64 {
        self.glass_g + self.liquid_g
    }
}

/// The bench, shared between the simulators (cheap to clone).
#[derive(Debug, Clone)]
pub struct Bench {
    state: Arc<Mutex<BenchState>>,
}

impl Default for Bench {
    fn default() -> Self {
        Self::new(SIM_GLASS_G)
    }
}

impl Bench {
    /// An empty glass of `glass_g` on the scale.
    pub fn new(glass_g: f64) -> Self {
        Self { state: Arc::new(Mutex::new(BenchState { glass_g, liquid_g: 0.0 })) }
    }

    /// What is on the scale now.
    pub fn state(&self) -> BenchState {
        match self.state.lock() {
            Ok(s) => *s,
            Err(p) => *p.into_inner(),
        }
    }

    fn with(&self, f: impl FnOnce(&mut BenchState)) {
        match self.state.lock() {
            Ok(mut s) => f(&mut s),
            Err(p) => f(&mut p.into_inner()),
        }
    }

    /// The pour put `grams` more in the glass.
    pub fn pour(&self, grams: f64) {
        if grams.is_finite() && grams > 0.0 {
            self.with(|s| s.liquid_g += grams);
        }
    }

    /// The operator emptied the glass.
    pub fn empty_glass(&self) {
        self.with(|s| s.liquid_g = 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pours_add_up_and_emptying_leaves_the_glass() {
        let b = Bench::new(150.0);
        let other = b.clone();
        b.pour(20.0);
        other.pour(5.5);
        b.pour(f64::NAN);
        b.pour(-3.0);
        assert_eq!(b.state().gross_g(), 175.5);
        other.empty_glass();
        assert_eq!(b.state(), BenchState { glass_g: 150.0, liquid_g: 0.0 });
    }
}
