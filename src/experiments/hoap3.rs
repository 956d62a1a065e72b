//! Humanoids 2009 §III as the paper runs it: goal learning for a two-phase pouring action
//! — an approach DMP to the learned goal, sequenced without a stop into the fixed,
//! demonstrated pour ([`crate::two_phase`]).
//!
//! * HOAP-3: the learner explores `(x, y)`; the height follows the plane of eq. 13,
//!   `z = 0.5 ((x − 0.1) + (−0.14 − y)) + 0.01`; σ_V = 0.5 cm, N = 2000.
//! * PA-10: the learner explores `(y, z)` at a fixed `x`; σ_V = 2.1 cm, N = 2000.
//!
//! Both run 10 exploratory paths ("trials") of 8 pouring attempts with the paper's
//! improvements (§III.D, all in [`Vfa`]): the next path restarts from the best goal of the
//! previous one, the step shortens path by path, the smoothing `c` falls by 0.1 per path.
//! The reward is the fraction of the fill that lands in the glass.
//!
//! The pouring model is planar in `(y, z)` (the stream leaves sideways, towards −y); the
//! wrist's forward offset `x − x_glass` enters as the offset of the stream's plane from the
//! glass axis, taken at the first sample at which liquid flows (`φ > π/2`). By then the
//! approach's x has settled (the pour does not move x).

use thiserror::Error;

use crate::dmp::{DmpParams, DmpState, Order};
use crate::error::ParamError;
use crate::learn::vfa::{GoalDim, Vfa, VfaConfig};
use crate::lfd::FitMethod;
use crate::pouring::{PourError, PourGeometry, PourTrace, simulate_into};
use crate::task::Range;
use crate::two_phase::{PourMovement, TwoPhase, TwoPhaseError, TwoPhaseTrial, TwoPhaseWork};

/// Errors of the hoap3 experiment.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Hoap3Error {
    /// The two-phase trial could not be built or run.
    #[error(transparent)]
    TwoPhase(#[from] TwoPhaseError),
    /// The pouring model refused the trajectory.
    #[error(transparent)]
    Pour(#[from] PourError),
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The demonstration lacks a column.
    #[error("the pouring demonstration needs a `{0}` column")]
    MissingColumn(&'static str),
}

/// A demonstration sampled uniformly (the binary reads and resamples the CSV).
#[derive(Debug, Clone, PartialEq)]
pub struct UniformDemo {
    /// Time between samples (s); both phases' DMPs integrate with it ([`phase_params`]).
    pub dt_s: f64,
    /// Columns by name (`y`, `z`, `phi`), each with the same number of samples.
    pub columns: Vec<(String, Vec<f64>)>,
}

/// DMP parameters of both phases: critically damped (`D = 2√K`, as Humanoids requires
/// for sequencing), `τ = 1`, `H = 10`, 15 kernels, `dt` of the demonstration.
pub fn phase_params(order: Order, dt_s: f64, steps: usize) -> DmpParams {
    DmpParams { k: 36.0, d: 12.0, tau_s: 1.0, dt_s, steps, order, filter_h: 10.0, ..DmpParams::simulation() }
}

/// Fits the pouring movement (columns `y`, `z`, `phi`) with global regression (Humanoids
/// eq. 8–10) in the given order, and adds a still `x` in front: DOFs `[x, y, z, phi]`.
pub fn pour_movement(demo: &UniformDemo, order: Order) -> Result<PourMovement, Hoap3Error> {
    let col = |name: &'static str| -> Result<&[f64], Hoap3Error> {
        demo.columns.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice()).ok_or(Hoap3Error::MissingColumn(name))
    };
    let (y, z, phi) = (col("y")?, col("z")?, col("phi")?);
    let params = phase_params(order, demo.dt_s, y.len());
    let pour = PourMovement::fit(&params, &[("y", y), ("z", z), ("phi", phi)], FitMethod::LeastSquares)?;
    Ok(pour.with_still_dof(0, "x"))
}

/// Which robot's plane is explored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// HOAP-3: state `(x, y)`, height from eq. 13.
    Hoap3,
    /// PA-10: state `(y, z)` at a fixed `x`.
    Pa10,
}

/// One plane's learning set-up.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneConfig {
    /// HOAP-3 `(x, y)` or PA-10 `(y, z)`: what a state means and which random stream is used.
    pub plane: Plane,
    /// Exploratory paths ("trials" in Humanoids).
    pub trials: usize,
    /// Pouring attempts per path.
    pub attempts: usize,
    /// Goal-learner parameters (kernels `N`, width σ_V, step, rates); the box is set by the ranges.
    pub vfa: VfaConfig,
    /// The learner's first goal (state coordinates, m).
    pub first_goal: [f64; 2],
    /// Range of the first state coordinate (x for HOAP-3, y for PA-10).
    pub range_0: Range,
    /// Range of the second state coordinate (y for HOAP-3, z for PA-10).
    pub range_1: Range,
    /// Wrist position `(x, y, z)` at the start of every approach (at rest, upright).
    pub start_pose_m: [f64; 3],
    /// Fixed forward position of the PA-10 wrist (m; ignored for HOAP-3).
    pub fixed_x_m: f64,
    /// Glass axis `(x, y)` (m).
    pub glass_m: [f64; 2],
    /// Glass rim height (m).
    pub glass_rim_z_m: f64,
    /// Samples of the approach before the pour takes over.
    pub join_steps: usize,
    /// Order of both phases.
    pub order: Order,
}

impl PlaneConfig {
    /// HOAP-3 (σ_V = 0.5 cm, N = 2000, 10 × 8); join at 0.8 s, before the approach rests.
    pub fn hoap3() -> Self {
        Self {
            plane: Plane::Hoap3,
            trials: 10,
            attempts: 8,
            vfa: VfaConfig { kernels: 2000, sigma_m: 0.005, step_m: 0.02, ..VfaConfig::default() },
            first_goal: [0.12, -0.12],
            range_0: Range::new(0.08, 0.22),
            range_1: Range::new(-0.26, -0.06),
            start_pose_m: [0.10, -0.08, 0.08],
            fixed_x_m: 0.15,
            glass_m: [0.15, -0.18],
            glass_rim_z_m: -0.05,
            join_steps: 48,
            order: Order::Third,
        }
    }

    /// PA-10 (σ_V = 2.1 cm, N = 2000, 10 × 8) at the glass's x: explores `(y, z)`.
    pub fn pa10() -> Self {
        Self {
            plane: Plane::Pa10,
            vfa: VfaConfig { kernels: 2000, sigma_m: 0.021, ..VfaConfig::default() },
            first_goal: [-0.10, 0.10],
            range_0: Range::new(-0.30, -0.02),
            range_1: Range::new(-0.02, 0.20),
            ..Self::hoap3()
        }
    }

    /// Approach goal `(x, y, z)` for a state.
    pub fn wrist_goal(&self, s: [f64; 2]) -> [f64; 3] {
        match self.plane {
            Plane::Hoap3 => [s[0], s[1], hoap3_plane_z(s[0], s[1])],
            Plane::Pa10 => [self.fixed_x_m, s[0], s[1]],
        }
    }

    /// Stream of random numbers of this plane (HOAP-3 and PA-10 draw from different ones).
    fn stream_tag(&self) -> u64 {
        match self.plane {
            Plane::Hoap3 => 0,
            Plane::Pa10 => 1 << 32,
        }
    }
}

/// Height of the HOAP-3 wrist on the plane of Humanoids eq. 13.
pub fn hoap3_plane_z(x_m: f64, y_m: f64) -> f64 {
    0.5 * ((x_m - 0.1) + (-0.14 - y_m)) + 0.01
}

/// The two-phase trial on one plane with reusable buffers: goal in, reward out.
#[derive(Debug, Clone)]
pub struct PlaneTask {
    cfg: PlaneConfig,
    two_phase: TwoPhase,
    work: TwoPhaseWork,
    trial: TwoPhaseTrial,
    trace: PourTrace,
    geometry: PourGeometry,
}

impl PlaneTask {
    /// Builds the trial from the set-up and the fitted pour (DOFs `[x, y, z, phi]`).
    pub fn new(cfg: &PlaneConfig, pour: &PourMovement) -> Result<Self, Hoap3Error> {
        let order = pour.params.order;
        let two_phase = TwoPhase {
            approach: phase_params(order, pour.params.dt_s, 2),
            join_steps: cfg.join_steps,
            pour: pour.clone(),
        };
        let work = two_phase.work()?;
        let geometry = PourGeometry {
            glass_center_y_m: cfg.glass_m[1],
            glass_rim_z_m: cfg.glass_rim_z_m,
            pour_direction: -1.0,
            ..PourGeometry::simulation()
        };
        geometry.validate()?;
        Ok(Self {
            cfg: cfg.clone(),
            two_phase,
            work,
            trial: TwoPhaseTrial { tracks: Vec::new(), join: 0, joins: Vec::new() },
            trace: PourTrace::default(),
            geometry,
        })
    }

    /// The approach parameters, the join and the fitted pour every trial of this task runs.
    pub fn two_phase(&self) -> &TwoPhase {
        &self.two_phase
    }

    /// Runs the trial to state `s` and returns the fraction of the fill in the glass.
    pub fn reward(&mut self, s: [f64; 2]) -> Result<f64, Hoap3Error> {
        let [gx, gy, gz] = self.cfg.wrist_goal(s);
        let [sx, sy, sz] = self.cfg.start_pose_m;
        let start = [DmpState::at_rest(sx), DmpState::at_rest(sy), DmpState::at_rest(sz), DmpState::at_rest(0.0)];
        self.two_phase.run_into(&mut self.work, &start, &[gx, gy, gz, 0.0], &mut self.trial)?;
        let [x, y, z, phi] = match self.trial.tracks.as_slice() {
            [x, y, z, phi] => [x, y, z, phi],
            _ => {
                return Err(
                    TwoPhaseError::Length { what: "trial DOFs", got: self.trial.tracks.len(), expected: 4 }.into()
                );
            }
        };
        let flow_start = phi.position.iter().position(|p| *p > std::f64::consts::FRAC_PI_2).unwrap_or(0);
        let x_at_flow = x.position.get(flow_start).copied().unwrap_or(gx);
        let geom = PourGeometry { glass_offset_x_m: x_at_flow - self.cfg.glass_m[0], ..self.geometry.clone() };
        simulate_into(
            &geom,
            &y.position,
            &z.position,
            &phi.position,
            self.two_phase.pour.params.dt_s,
            &mut self.trace,
        )?;
        Ok(self.trace.total_target())
    }

    /// The last trial's output (DOFs `[x, y, z, phi]`) and join.
    pub fn last_trial(&self) -> &TwoPhaseTrial {
        &self.trial
    }
}

/// One learning run on a plane.
#[derive(Debug, Clone)]
pub struct PlaneRun {
    /// Fraction of the fill that reached the glass, `[path][attempt]` (`trials` × `attempts`).
    pub rewards: Vec<Vec<f64>>,
    /// The goal learner at the end (value function, goals tried).
    pub vfa: Vfa,
    /// Largest |acceleration jump| at the join over the wrist's x, y, z (m/s²) and of the
    /// tilt φ (rad/s²), over the run's attempts.
    pub acceleration_jump: JoinJump,
}

/// The largest |acceleration jump| at the join, per kind of DOF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JoinJump {
    /// Over x, y and z (m/s²).
    pub wrist_m_s2: f64,
    /// The largest |jump| of the tilt φ (rad/s²).
    pub tilt_rad_s2: f64,
}

impl JoinJump {
    /// The larger of each.
    pub fn max(self, other: JoinJump) -> JoinJump {
        JoinJump {
            wrist_m_s2: self.wrist_m_s2.max(other.wrist_m_s2),
            tilt_rad_s2: self.tilt_rad_s2.max(other.tilt_rad_s2),
        }
    }
}

/// Runs one learning run: `trials` paths × `attempts`, random numbers from
/// `rng::stream(seed, run, tag + k)`.
pub fn run_plane(cfg: &PlaneConfig, pour: &PourMovement, seed: u64, run: u64) -> Result<PlaneRun, Hoap3Error> {
    let mut task = PlaneTask::new(cfg, pour)?;
    let mut vfa = Vfa::new(
        cfg.vfa.clone(),
        vec![GoalDim { range: cfg.range_0, scale: 1.0 }, GoalDim { range: cfg.range_1, scale: 1.0 }],
        &cfg.first_goal,
    )?;
    let mut rewards = Vec::with_capacity(cfg.trials);
    let mut acceleration_jump = JoinJump::default();
    for trial in 0..cfg.trials {
        let mut row = Vec::with_capacity(cfg.attempts);
        for attempt in 0..cfg.attempts {
            let g = [vfa.current()[0], vfa.current().get(1).copied().unwrap_or(0.0)];
            let reward = task.reward(g)?;
            // DOFs [x, y, z, φ]
            let jumps: Vec<f64> = task.last_trial().acceleration_jumps().iter().map(|j| j.abs()).collect();
            let (wrist, tilt) = jumps.split_at(jumps.len().saturating_sub(1));
            acceleration_jump = acceleration_jump.max(JoinJump {
                wrist_m_s2: wrist.iter().copied().fold(0.0, f64::max),
                tilt_rad_s2: tilt.first().copied().unwrap_or(0.0),
            });
            let k = (trial * cfg.attempts + attempt) as u64;
            let mut rng = crate::rng::stream(seed, run, cfg.stream_tag() + k);
            vfa.observe(&g, reward, &mut rng);
            row.push(reward);
        }
        vfa.end_epoch();
        rewards.push(row);
    }
    Ok(PlaneRun { rewards, vfa, acceleration_jump })
}

/// The reward of the two-phase trial sampled on a grid over the explored plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    /// Grid along the first state coordinate (m).
    pub xs: Vec<f64>,
    /// Grid along the second state coordinate (m).
    pub ys: Vec<f64>,
    /// Reward at `(xs[i], ys[j])`, row-major by `j` (`rewards[j * xs.len() + i]`).
    pub rewards: Vec<f64>,
}

impl Contour {
    /// Best sampled reward and where it is.
    pub fn best(&self) -> (f64, [f64; 2]) {
        let mut best = (f64::NEG_INFINITY, [f64::NAN, f64::NAN]);
        for (j, y) in self.ys.iter().enumerate() {
            for (i, x) in self.xs.iter().enumerate() {
                let r = self.rewards[j * self.xs.len() + i];
                if r > best.0 {
                    best = (r, [*x, *y]);
                }
            }
        }
        best
    }

    /// The iso-line of the reward at `level` as line segments, by marching squares
    /// (Lorensen & Cline 1987, in 2-D): in every grid cell, the points where the level
    /// crosses an edge (linear interpolation between the corners) joined in pairs; a
    /// saddle cell (opposite corners on the same side) is split by the cell's mean.
    pub fn iso_line(&self, level: f64) -> Vec<[[f64; 2]; 2]> {
        let (nx, ny) = (self.xs.len(), self.ys.len());
        let mut out = Vec::new();
        if nx < 2 || ny < 2 || self.rewards.len() != nx * ny {
            return out;
        }
        let r = |i: usize, j: usize| self.rewards[j * nx + i];
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                // corners counter-clockwise from the lower left
                let c = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let v = c.map(|(a, b)| r(a, b));
                if v.iter().any(|x| !x.is_finite()) {
                    continue;
                }
                let p = c.map(|(a, b)| [self.xs[a], self.ys[b]]);
                let mut cross = Vec::with_capacity(4);
                for e in 0..4 {
                    let (a, b) = (e, (e + 1) % 4);
                    if (v[a] < level) != (v[b] < level) {
                        let t = (level - v[a]) / (v[b] - v[a]);
                        cross.push([p[a][0] + t * (p[b][0] - p[a][0]), p[a][1] + t * (p[b][1] - p[a][1])]);
                    }
                }
                match cross.len() {
                    2 => out.push([cross[0], cross[1]]),
                    4 => {
                        // a saddle: the mean decides which corners the high region joins
                        let centre_high = v.iter().sum::<f64>() / 4.0 >= level;
                        let corner0_high = v[0] >= level;
                        if centre_high == corner0_high {
                            out.push([cross[0], cross[1]]);
                            out.push([cross[2], cross[3]]);
                        } else {
                            out.push([cross[0], cross[3]]);
                            out.push([cross[1], cross[2]]);
                        }
                    }
                    _ => {}
                }
            }
        }
        out
    }
}

/// Samples the reward on an `n0 × n1` grid spanning the plane's ranges.
pub fn contour(cfg: &PlaneConfig, pour: &PourMovement, n0: usize, n1: usize) -> Result<Contour, Hoap3Error> {
    let mut task = PlaneTask::new(cfg, pour)?;
    let span = |r: Range, n: usize| -> Vec<f64> {
        let n = n.max(2);
        (0..n).map(|i| if i == n - 1 { r.max } else { r.min + r.width() * i as f64 / (n - 1) as f64 }).collect()
    };
    let (xs, ys) = (span(cfg.range_0, n0), span(cfg.range_1, n1));
    let mut rewards = Vec::with_capacity(xs.len() * ys.len());
    for y in &ys {
        for x in &xs {
            rewards.push(task.reward([*x, *y])?);
        }
    }
    Ok(Contour { xs, ys, rewards })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_iso_line_of_a_cone_is_a_closed_ring_at_its_radius() {
        // reward 1 − r on a grid over [−1, 1]²: the 0.47 line is the circle r = 0.53 (a
        // radius through no grid point)
        let n = 41;
        let xs: Vec<f64> = (0..n).map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64).collect();
        let rewards: Vec<f64> = (0..n * n).map(|k| 1.0 - xs[k % n].hypot(xs[k / n])).collect();
        let c = Contour { xs: xs.clone(), ys: xs, rewards };
        let segs = c.iso_line(0.47);
        assert!(segs.len() > 20);
        for s in &segs {
            for p in s {
                assert!((p[0].hypot(p[1]) - 0.53).abs() < 0.01, "{p:?}");
            }
        }
        // closed: every end point is the end point of another segment too
        let ends: Vec<[f64; 2]> = segs.iter().flatten().copied().collect();
        for p in &ends {
            let same = ends.iter().filter(|q| (q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12).count();
            assert_eq!(same, 2, "{p:?}");
        }
        // above the top, nothing
        assert!(c.iso_line(1.5).is_empty());
    }
}
