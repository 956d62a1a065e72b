//! The Bernoulli pouring model (RAS §2.3, eq. 3–6) and the task costs (eq. 13, 14).
//!
//! The paper gives the physics; the geometry is ours ([`PourGeometry`], documented in
//! the README with the reasons for each number):
//!
//! * The wrist holds the bottle by its neck; the neck is at the wrist position `(y, z)`
//!   and the bottle rotates about it by the tilt `φ` (0 upright, π upside down). The
//!   stream leaves along the bottle axis, towards `pour_direction · y` sideways.
//! * Liquid above the neck: `h_l = V / A_bottle · (−cos φ)`; no flow for `h_l ≤ 0`, so
//!   flow starts only past `φ = π/2`. Exit speed `v₀ = √(2 g h_l)` (eq. 3), flow
//!   `A_neck v₀` (eq. 6); the volume leaving in one step is `min(V, A_neck v₀ dt)`.
//! * Free fall from the neck to the rim height `h = z − z_rim` (eq. 4–5, with the
//!   downward exit speed `−v₀ cos φ ≥ 0`):
//!   `t_fall = (v₀ cos φ + √((v₀ cos φ)² + 2 g h)) / g`, landing at
//!   `y + pour_direction · v₀ sin φ · t_fall`. Inside the glass opening the volume
//!   counts as target, otherwise it is spilled; once the glass is full, the excess spills.
//! * The tilt is hard-limited to `[0, max_tilt_rad]` before the model sees it (the
//!   robot does the same at `7π/9`, RAS §2.2).
//!
//! Volumes are reported as fractions of the fill (the paper normalises the fill to 1 in
//! simulation); the robot cost is in grams (`fill_g`, 1 ml of water = 1 g).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::{self, ParamError};

/// Geometry and physics constants of the pouring set-up. SI units throughout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PourGeometry {
    /// Horizontal position of the glass axis (m).
    pub glass_center_y_m: f64,
    /// Inner radius of the glass opening (m).
    pub glass_radius_m: f64,
    /// Height of the glass rim (m), in the wrist's coordinate frame.
    pub glass_rim_z_m: f64,
    /// Inner height of the glass (m); with the radius it sets the capacity.
    pub glass_height_m: f64,
    /// Inner radius of the bottle body (m).
    pub bottle_radius_m: f64,
    /// Radius of the bottle's neck opening (m).
    pub neck_radius_m: f64,
    /// Volume of liquid in the bottle at the start (m³).
    pub fill_volume_m3: f64,
    /// Gravitational acceleration `g` of the exit speed (eq. 3) and the stream's fall (m/s²), > 0.
    pub gravity_m_s2: f64,
    /// Side the stream leaves towards: −1 pours towards −y, +1 towards +y. The default
    /// +1 has the neck turn back towards the arm's side (+y): the wrist must travel past
    /// the glass before tilting, so a tilt that is not timed with the approach spills.
    pub pour_direction: f64,
    /// Largest tilt the model accepts; larger tilts are hard-limited to it (rad).
    pub max_tilt_rad: f64,
    /// Offset of the wrist's plane from the glass axis along x (m); 0 for the planar
    /// RAS set-up, non-zero when the wrist also moves forward (Humanoids' HOAP-3).
    pub glass_offset_x_m: f64,
}

impl Default for PourGeometry {
    fn default() -> Self {
        Self::simulation()
    }
}

impl PourGeometry {
    /// The simulation set-up (RAS Table 1 workspace, geometry calibrated — see README).
    pub fn simulation() -> Self {
        Self {
            glass_center_y_m: -0.25,
            glass_radius_m: 0.035,
            glass_rim_z_m: -0.20,
            glass_height_m: 0.12,
            bottle_radius_m: 0.035,
            neck_radius_m: 0.012,
            fill_volume_m3: 190e-6,
            gravity_m_s2: 9.81,
            pour_direction: 1.0,
            max_tilt_rad: std::f64::consts::PI,
            glass_offset_x_m: 0.0,
        }
    }

    /// The simulated real robot: same glass, tilt limited to `7π/9` (RAS §2.2).
    pub fn robot() -> Self {
        Self { max_tilt_rad: 7.0 * std::f64::consts::PI / 9.0, ..Self::simulation() }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        error::finite("glass_center_y_m", self.glass_center_y_m)?;
        error::positive("glass_radius_m", self.glass_radius_m)?;
        error::finite("glass_rim_z_m", self.glass_rim_z_m)?;
        error::finite("glass_offset_x_m", self.glass_offset_x_m)?;
        error::positive("glass_height_m", self.glass_height_m)?;
        error::positive("bottle_radius_m", self.bottle_radius_m)?;
        error::positive("neck_radius_m", self.neck_radius_m)?;
        if self.neck_radius_m > self.bottle_radius_m {
            return Err(ParamError {
                name: "neck_radius_m",
                value: self.neck_radius_m,
                expected: "no larger than bottle_radius_m",
            });
        }
        error::positive("fill_volume_m3", self.fill_volume_m3)?;
        error::positive("gravity_m_s2", self.gravity_m_s2)?;
        if self.pour_direction != 1.0 && self.pour_direction != -1.0 {
            return Err(ParamError { name: "pour_direction", value: self.pour_direction, expected: "-1 or +1" });
        }
        if !(self.max_tilt_rad.is_finite() && self.max_tilt_rad > 0.0 && self.max_tilt_rad <= std::f64::consts::PI) {
            return Err(ParamError { name: "max_tilt_rad", value: self.max_tilt_rad, expected: "in (0, π]" });
        }
        Ok(())
    }

    /// Area of the bottle body cross-section (m²).
    pub fn bottle_area_m2(&self) -> f64 {
        std::f64::consts::PI * self.bottle_radius_m * self.bottle_radius_m
    }

    /// Area of the neck opening (m²), `A` of eq. 6.
    pub fn neck_area_m2(&self) -> f64 {
        std::f64::consts::PI * self.neck_radius_m * self.neck_radius_m
    }

    /// Capacity of the glass as a fraction of the fill.
    pub fn glass_capacity(&self) -> f64 {
        std::f64::consts::PI * self.glass_radius_m * self.glass_radius_m * self.glass_height_m / self.fill_volume_m3
    }

    /// Liquid height above the neck `h_l` for volume `volume_m3` at tilt `phi_rad`.
    pub fn liquid_head_m(&self, volume_m3: f64, phi_rad: f64) -> f64 {
        volume_m3 / self.bottle_area_m2() * (-phi_rad.cos())
    }

    /// Exit speed `v₀` of eq. 3 (0 for `h_l ≤ 0`).
    pub fn exit_speed_m_s(&self, volume_m3: f64, phi_rad: f64) -> f64 {
        let h = self.liquid_head_m(volume_m3, phi_rad);
        if h > 0.0 { (2.0 * self.gravity_m_s2 * h).sqrt() } else { 0.0 }
    }

    /// Fall time from the neck at height `z_m` to the rim, for exit speed `v0` at tilt
    /// `phi_rad` (eq. 5). A neck at or below the rim has fall time 0.
    pub fn fall_time_s(&self, z_m: f64, v0: f64, phi_rad: f64) -> f64 {
        let h = (z_m - self.glass_rim_z_m).max(0.0);
        let vc = v0 * phi_rad.cos(); // ≤ 0 whenever liquid flows
        let g = self.gravity_m_s2;
        (vc + (vc * vc + 2.0 * g * h).sqrt()) / g
    }

    /// Where the stream leaving the neck at `(y_m, z_m)` crosses the rim height.
    pub fn landing_y_m(&self, y_m: f64, z_m: f64, v0: f64, phi_rad: f64) -> f64 {
        y_m + self.pour_direction * v0 * phi_rad.sin() * self.fall_time_s(z_m, v0, phi_rad)
    }

    /// The stream for a side view: `n` points `(y, z)` of the free-fall parabola from the
    /// neck at `(y_m, z_m)` to the rim height, for volume `volume_m3` in the bottle at tilt
    /// `phi_rad` (empty when nothing flows). The last point is [`Self::landing_y_m`].
    pub fn stream_points(&self, y_m: f64, z_m: f64, volume_m3: f64, phi_rad: f64, n: usize) -> Vec<(f64, f64)> {
        let phi = phi_rad.clamp(0.0, self.max_tilt_rad);
        let v0 = self.exit_speed_m_s(volume_m3, phi);
        if v0 <= 0.0 || n < 2 {
            return Vec::new();
        }
        let t_end = self.fall_time_s(z_m, v0, phi);
        let (vy, vz) = (self.pour_direction * v0 * phi.sin(), v0 * phi.cos());
        (0..n)
            .map(|i| {
                let t = t_end * i as f64 / (n - 1) as f64;
                (y_m + vy * t, z_m + vz * t - 0.5 * self.gravity_m_s2 * t * t)
            })
            .collect()
    }

    /// True when a stream crossing the rim height at `y_m` enters the glass opening
    /// (a disc of `glass_radius_m` around the glass axis, `glass_offset_x_m` away in x).
    pub fn lands_in_glass(&self, y_m: f64) -> bool {
        let dy = y_m - self.glass_center_y_m;
        dy * dy + self.glass_offset_x_m * self.glass_offset_x_m <= self.glass_radius_m * self.glass_radius_m
    }
}

/// Errors of the pouring model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PourError {
    /// Geometry parameter out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The three coordinate series have different lengths.
    #[error("trajectory series differ in length: y {y}, z {z}, phi {phi}")]
    Mismatched {
        /// Length of the `y_m` series.
        y: usize,
        /// Length of the `z_m` series.
        z: usize,
        /// Length of the `phi_rad` series.
        phi: usize,
    },
    /// A trajectory sample is NaN or infinite.
    #[error("trajectory sample {index} ({coordinate}) is not finite")]
    NonFinite {
        /// Index of the first step with a non-finite coordinate (from 0).
        index: usize,
        /// `"y"`, `"z"` or `"phi"`: the first non-finite coordinate at that step, in that order.
        coordinate: &'static str,
    },
}

/// Per-step outcome of one pour, volumes as fractions of the fill.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PourTrace {
    /// Volume that entered the glass in each step (`a_target(t)`).
    pub target: Vec<f64>,
    /// Volume spilled in each step (`a_spill(t)`).
    pub spill: Vec<f64>,
    /// Where the stream crossed the rim height in each step (m); NaN when nothing flowed.
    pub landing_y_m: Vec<f64>,
    /// Volume left in the bottle at the end.
    pub remaining: f64,
}

impl PourTrace {
    /// Total volume in the glass.
    pub fn total_target(&self) -> f64 {
        self.target.iter().sum()
    }

    /// Total volume spilled over all steps, as a fraction of the fill.
    pub fn total_spill(&self) -> f64 {
        self.spill.iter().sum()
    }

    fn reset(&mut self, steps: usize) {
        for v in [&mut self.target, &mut self.spill, &mut self.landing_y_m] {
            v.clear();
            v.resize(steps, 0.0);
        }
        self.remaining = 1.0;
    }
}

/// Runs the model over a trajectory sampled every `dt_s` (allocation-free once `out`
/// has the right length).
pub fn simulate_into(
    geom: &PourGeometry,
    y_m: &[f64],
    z_m: &[f64],
    phi_rad: &[f64],
    dt_s: f64,
    out: &mut PourTrace,
) -> Result<(), PourError> {
    geom.validate()?;
    error::positive("dt_s", dt_s)?;
    if y_m.len() != z_m.len() || y_m.len() != phi_rad.len() {
        return Err(PourError::Mismatched { y: y_m.len(), z: z_m.len(), phi: phi_rad.len() });
    }
    out.reset(y_m.len());
    let fill = geom.fill_volume_m3;
    let capacity = geom.glass_capacity();
    let (bottle_area, neck_area, g) = (geom.bottle_area_m2(), geom.neck_area_m2(), geom.gravity_m_s2);
    let mut volume = fill;
    let mut in_glass = 0.0;
    for t in 0..y_m.len() {
        let (y, z, raw_phi) = (y_m[t], z_m[t], phi_rad[t]);
        for (v, name) in [(y, "y"), (z, "z"), (raw_phi, "phi")] {
            if !v.is_finite() {
                return Err(PourError::NonFinite { index: t, coordinate: name });
            }
        }
        let phi = raw_phi.clamp(0.0, geom.max_tilt_rad);
        // the same arithmetic as `exit_speed_m_s`, `fall_time_s` and `landing_y_m`, with
        // cos φ and the areas computed once per step (bit-identical results, tested)
        let cos_phi = phi.cos();
        let head_m = volume / bottle_area * (-cos_phi);
        if head_m <= 0.0 || volume <= 0.0 {
            out.landing_y_m[t] = f64::NAN;
            continue;
        }
        let v0 = (2.0 * g * head_m).sqrt();
        let leaving = (neck_area * v0 * dt_s).min(volume);
        volume -= leaving;
        let frac = leaving / fill;
        let fall_m = (z - geom.glass_rim_z_m).max(0.0);
        let vc = v0 * cos_phi;
        let t_fall = (vc + (vc * vc + 2.0 * g * fall_m).sqrt()) / g;
        let land = y + geom.pour_direction * v0 * phi.sin() * t_fall;
        out.landing_y_m[t] = land;
        if geom.lands_in_glass(land) {
            let room = (capacity - in_glass).max(0.0);
            let kept = frac.min(room);
            in_glass += kept;
            out.target[t] = kept;
            out.spill[t] = frac - kept;
        } else {
            out.spill[t] = frac;
        }
    }
    out.remaining = volume / fill;
    Ok(())
}

/// Allocating convenience wrapper of [`simulate_into`].
pub fn simulate(
    geom: &PourGeometry,
    y_m: &[f64],
    z_m: &[f64],
    phi_rad: &[f64],
    dt_s: f64,
) -> Result<PourTrace, PourError> {
    let mut out = PourTrace::default();
    simulate_into(geom, y_m, z_m, phi_rad, dt_s, &mut out)?;
    Ok(out)
}

/// A cost split into per-step (immediate) costs and a terminal cost.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostTrace {
    /// Immediate cost `q(t)` of each step.
    pub per_step: Vec<f64>,
    /// Terminal cost `q_terminal`, added once: in simulation the fill left in the bottle, on
    /// the robot the spilled grams of eq. 14.
    pub terminal: f64,
}

impl CostTrace {
    /// `Q = q_terminal + Σ_t q(t)`.
    pub fn total(&self) -> f64 {
        self.terminal + self.per_step.iter().sum::<f64>()
    }

    /// A cost that has only a terminal part (the robot cost, eq. 14), spread over `steps`.
    pub fn terminal_only(steps: usize, terminal: f64) -> Self {
        Self { per_step: vec![0.0; steps], terminal }
    }
}

/// Penalty factor of eq. 13 for spill before anything reached the glass.
pub const EARLY_SPILL_FACTOR: f64 = 10.0;

/// The simulation cost (RAS eq. 13 + terminal): `q(t) = 10 a_spill(t)` while nothing
/// has reached the glass yet (including step t), `a_spill(t)` afterwards; the terminal
/// cost is the liquid left in the bottle. Maximum ≈ 10 (everything spilled early).
pub fn simulation_cost_into(trace: &PourTrace, out: &mut CostTrace) {
    out.per_step.clear();
    let mut reached = false;
    for (spill, target) in trace.spill.iter().zip(&trace.target) {
        reached |= *target > 0.0;
        out.per_step.push(if reached { *spill } else { EARLY_SPILL_FACTOR * spill });
    }
    out.terminal = trace.remaining;
}

/// Allocating wrapper of [`simulation_cost_into`].
pub fn simulation_cost(trace: &PourTrace) -> CostTrace {
    let mut c = CostTrace::default();
    simulation_cost_into(trace, &mut c);
    c
}

/// The robot cost (RAS eq. 14): spilled grams = fill − what the scale says is in the
/// glass. A false zero reading therefore looks like a total spill, which is why readings
/// are validated before they reach a learner.
pub fn robot_cost_g(fill_g: f64, glass_reading_g: f64) -> f64 {
    fill_g - glass_reading_g
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn constant(n: usize, v: f64) -> Vec<f64> {
        vec![v; n]
    }

    #[test]
    fn no_flow_at_or_below_horizontal() {
        let g = PourGeometry::simulation();
        for phi in [0.0, 0.5, 1.0, PI / 2.0] {
            assert_eq!(g.exit_speed_m_s(g.fill_volume_m3, phi), 0.0, "φ = {phi}");
            let tr = simulate(&g, &constant(50, -0.25), &constant(50, 0.0), &constant(50, phi), 0.01).unwrap();
            assert_eq!(tr.remaining, 1.0);
            assert_eq!(tr.total_spill() + tr.total_target(), 0.0);
        }
        assert!(g.exit_speed_m_s(g.fill_volume_m3, PI / 2.0 + 0.01) > 0.0);
    }

    #[test]
    fn flow_is_proportional_to_square_root_of_head() {
        let g = PourGeometry::simulation();
        // h_l ∝ V at fixed tilt; flow = A v₀ = A √(2 g h_l)
        let v1 = g.exit_speed_m_s(100e-6, PI);
        let v4 = g.exit_speed_m_s(400e-6, PI);
        assert!((v4 / v1 - 2.0).abs() < 1e-12);
        // hand value: V = 190 ml, A_b = π·0.035², φ = π: h = 0.04937 m, v₀ = 0.9842 m/s
        let h = g.liquid_head_m(190e-6, PI);
        assert!((h - 190e-6 / (PI * 0.035 * 0.035)).abs() < 1e-15);
        assert!((g.exit_speed_m_s(190e-6, PI) - (2.0 * 9.81 * h).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn fall_time_matches_free_fall() {
        let g = PourGeometry::simulation();
        // zero exit speed: t = √(2h/g); h = 0.2 m
        assert!((g.fall_time_s(0.0, 0.0, PI) - (2.0 * 0.2 / 9.81f64).sqrt()).abs() < 1e-12);
        // straight down at 1 m/s over 0.2 m: 0.2 = t + 4.905 t²
        let t = g.fall_time_s(0.0, 1.0, PI);
        assert!((t + 4.905 * t * t - 0.2).abs() < 1e-12);
        // neck below the rim: lands at once
        assert_eq!(g.fall_time_s(-0.3, 1.0, PI), 0.0);
    }

    #[test]
    fn stream_points_run_from_the_neck_to_the_landing_point() {
        let g = PourGeometry::simulation();
        let (y, z, phi) = (-0.27, 0.0, 2.4);
        let pts = g.stream_points(y, z, g.fill_volume_m3, phi, 20);
        assert_eq!(pts.len(), 20);
        assert_eq!(pts[0], (y, z));
        let (ly, lz) = pts[19];
        let v0 = g.exit_speed_m_s(g.fill_volume_m3, phi);
        assert!((ly - g.landing_y_m(y, z, v0, phi)).abs() < 1e-12);
        assert!((lz - g.glass_rim_z_m).abs() < 1e-9, "ends at the rim height: {lz}");
        assert!(pts.windows(2).all(|w| w[1].1 < w[0].1), "falls all the way");
        assert!(g.stream_points(y, z, g.fill_volume_m3, 1.0, 20).is_empty(), "no flow below π/2");
    }

    #[test]
    fn mass_is_conserved() {
        let g = PourGeometry::simulation();
        let n = 200;
        let y: Vec<f64> = (0..n).map(|i| -0.1 - 0.2 * i as f64 / n as f64).collect();
        let z: Vec<f64> = (0..n).map(|i| 0.1 * (i as f64 * 0.05).sin()).collect();
        let phi: Vec<f64> = (0..n).map(|i| PI * i as f64 / n as f64 * 1.3).collect();
        let tr = simulate(&g, &y, &z, &phi, 0.01).unwrap();
        let total = tr.total_target() + tr.total_spill() + tr.remaining;
        assert!((total - 1.0).abs() < 1e-9, "{total}");
        assert!(tr.total_target() > 0.0 && tr.total_spill() > 0.0);
    }

    /// The simulation loop inlines the per-step formulas; they must agree bit for bit with
    /// the documented methods.
    #[test]
    fn simulation_loop_agrees_with_the_geometry_methods() {
        let g = PourGeometry::simulation();
        let n = 300;
        let y: Vec<f64> = (0..n).map(|i| -0.2 - 0.1 * (i as f64 * 0.03).sin()).collect();
        let z: Vec<f64> = (0..n).map(|i| 0.05 * (i as f64 * 0.02).cos()).collect();
        let phi: Vec<f64> = (0..n).map(|i| 3.2 * i as f64 / n as f64).collect();
        let tr = simulate(&g, &y, &z, &phi, 0.01).unwrap();
        let mut volume = g.fill_volume_m3;
        for t in 0..n {
            let p = phi[t].clamp(0.0, g.max_tilt_rad);
            let v0 = g.exit_speed_m_s(volume, p);
            if v0 <= 0.0 {
                assert!(tr.landing_y_m[t].is_nan());
                continue;
            }
            volume -= (g.neck_area_m2() * v0 * 0.01).min(volume);
            assert_eq!(tr.landing_y_m[t].to_bits(), g.landing_y_m(y[t], z[t], v0, p).to_bits(), "step {t}");
        }
        assert_eq!(
            (tr.remaining * g.fill_volume_m3).to_bits(),
            (volume / g.fill_volume_m3 * g.fill_volume_m3).to_bits()
        );
    }

    #[test]
    fn overflowing_glass_spills_the_excess() {
        let g = PourGeometry { glass_height_m: 0.01, ..PourGeometry::simulation() };
        let tr = simulate(&g, &constant(300, -0.25), &constant(300, -0.19), &constant(300, PI), 0.01).unwrap();
        assert!((tr.total_target() - g.glass_capacity()).abs() < 1e-12);
        assert!(tr.total_spill() > 0.0);
    }

    #[test]
    fn cost_eq_13_penalises_spill_before_first_target() {
        let trace = PourTrace {
            target: vec![0.0, 0.0, 0.3, 0.0],
            spill: vec![0.1, 0.2, 0.05, 0.1],
            landing_y_m: vec![0.0; 4],
            remaining: 0.25,
        };
        let c = simulation_cost(&trace);
        assert_eq!(c.per_step, vec![1.0, 2.0, 0.05, 0.1]);
        assert_eq!(c.terminal, 0.25);
        assert!((c.total() - 3.4).abs() < 1e-12);
        assert_eq!(robot_cost_g(190.0, 150.0), 40.0);
    }

    #[test]
    fn bad_geometry_and_trajectories_are_typed_errors() {
        let bad = PourGeometry { glass_radius_m: f64::NAN, ..PourGeometry::simulation() };
        assert!(matches!(
            simulate(&bad, &[0.0], &[0.0], &[0.0], 0.01),
            Err(PourError::Param(ParamError { name: "glass_radius_m", .. }))
        ));
        let g = PourGeometry::simulation();
        assert!(matches!(simulate(&g, &[0.0], &[0.0, 1.0], &[0.0], 0.01), Err(PourError::Mismatched { .. })));
        assert!(matches!(
            simulate(&g, &[0.0], &[0.0], &[f64::INFINITY], 0.01),
            Err(PourError::NonFinite { index: 0, coordinate: "phi" })
        ));
        assert!(matches!(simulate(&g, &[0.0], &[0.0], &[0.0], 0.0), Err(PourError::Param(_))));
    }
}
