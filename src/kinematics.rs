//! The Mitsubishi PA-10-7C as a kinematic chain: forward kinematics, the geometric
//! Jacobian, manipulability, and inverse kinematics of the pouring task's bottle-neck pose
//! with the seventh degree of freedom resolved in the null space.
//!
//! ## The chain
//!
//! Seven revolute joints S1 S2 S3 E1 E2 W1 W2 in modified (Craig) Denavit–Hartenberg form,
//! `T(i−1, i) = Rx(α_{i−1}) · Tx(a_{i−1}) · Rz(θ_i) · Tz(d_i)`, as the OpenBionics model
//! `modelMitsubishiPA10.m` writes it (OpenBionics, 2015, "Actual" size mode; its `l1` is
//! the base-to-shoulder height that model sets to 0 and comments as 31.7 cm):
//!
//! | joint | α_{i−1} | a_{i−1} | d_i (m)  |
//! |-------|---------|---------|----------|
//! | S1    | 0       | 0       | 0.317    |
//! | S2    | −π/2    | 0       | 0        |
//! | S3    | +π/2    | 0       | 0.450    |
//! | E1    | −π/2    | 0       | 0        |
//! | E2    | +π/2    | 0       | 0.480    |
//! | W1    | −π/2    | 0       | 0        |
//! | W2    | +π/2    | 0       | 0.070    |
//!
//! The lengths are Mitsubishi's (base to shoulder 0.317 m, shoulder to elbow 0.45 m, elbow
//! to wrist 0.48 m, wrist to flange 0.07 m). At `q = 0` the arm stands straight up with the
//! flange 1.317 m above the base. The shoulder (S1, S2, S3) and wrist (E2, W1, W2) axes
//! intersect, so the wrist centre is 0.07 m behind the flange on its axis.
//!
//! Joint position limits are the full ranges listed (commented) in the same OpenBionics
//! file: S1 ±177°, S2 ±90°, S3 ±174°, E1 ±137°, E2 ±255°, W1 ±165°, W2 ±255° (ARTE's
//! `PA-10_7DOF/parameters.m` lists S2 ±91°; the tighter number is used). Joint speed limits
//! are those of the manufacturer's specification as quoted in the lab's hardware notes:
//! 1 rad/s (57°/s) for S1 and S2, 2 rad/s (114°/s) for S3 and E1, 2π rad/s (360°/s) for E2,
//! W1 and W2; ARTE's `velmax` (200–450°/s) is looser and not used. No public source gives
//! joint acceleration limits. ARTE's convention `accelmax = velmax / 0.1 s` (full speed
//! within 0.1 s) refuses nearly every trajectory the paper's procedure plans (the
//! second-order DMPs start with a step in acceleration, and the tilt's hard limit at 7π/9
//! stops W2 within one 1/60 s step; README "The PA-10's kinematics" has the numbers), so
//! the defaults allow full speed within 0.01 s: like the task-space gate's acceleration
//! limits they catch jumps and garbage, not the paper's own trajectories. Every number is a
//! field of [`ArmModel`]: a lab enters its own controller's numbers in the hardware config.
//!
//! ## The task's pose
//!
//! The pouring task moves the bottle's neck in the plane `x = plane_x_m` of the task frame
//! (RAS Fig. 1: x forward, y to the side, z up) and tilts the bottle by `φ` about the
//! neck, about the x axis: the neck frame is the task frame rotated by `Rx(−φ)`, so the
//! bottle's axis (the neck frame's z) leans towards +y as `φ` grows — the side the pouring
//! model's default `pour_direction = +1` pours to. [`ArmModel::base`] places the arm's base
//! in the task frame and [`ArmModel::tool`] the neck in the flange frame. The default tool
//! holds the bottle 0.12 m ahead of the flange on the flange's axis, with that axis
//! pointing forward (+x, parallel to the sagittal plane, as RAS §2.1 describes the wrist):
//! W2 alone could then tilt about the neck (the inverse kinematics, resolving towards
//! home, spreads a tilt over several joints).
//!
//! ## Inverse kinematics
//!
//! [`ArmModel::solve`] finds joints whose neck pose is a target pose: Gauss–Newton steps on
//! the 6-D pose error (position, and the rotation vector of `R_target · Rᵀ`) with the
//! damped, weighted pseudo-inverse, the redundancy resolved in the null space towards the
//! home posture: each step solves the linearised problem `min ‖W^½ (q + Δq − q_home)‖
//! subject to J Δq = e` (Nakamura, *Advanced Robotics: Redundancy and Optimization*, 1991;
//! the damped inverse after Wampler 1986 / Nakamura & Hanafusa 1986), with each joint
//! weighted by the inverse square of its half range, so that the distance from home is
//! measured in fractions of each joint's range; the home posture is chosen far from every
//! limit (see [`ArmModel::pa10`]), and the gate refuses what comes within the margin of
//! one. (No gradient pushes a joint away from its limit beyond that.) The solution is
//! therefore the home-nearest point of the self-motion manifold, a continuous function of
//! the target: [`ArmModel::solve_path`]
//! solves a whole trajectory with each sample warm-started from the last, and the joint
//! path is as smooth as the task path. Steps are clamped to the joint limits.
//!
//! ## What this module does not do
//!
//! No dynamics, no collision model (of the arm with itself, the table, the glass), no
//! elasticity or calibration error; it knows one arm (the PA-10-7C). It performs no I/O and
//! allocates only the joint path it returns.

use nalgebra::{Isometry3, Matrix6, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// Number of joints of the PA-10-7C.
pub const JOINTS: usize = 7;

/// Joint angles (rad), S1 … W2.
pub type Joints = [f64; JOINTS];

/// The joints' names, as Mitsubishi labels them.
pub const JOINT_NAMES: [&str; JOINTS] = ["S1", "S2", "S3", "E1", "E2", "W1", "W2"];

/// The geometric Jacobian of the neck point: rows `v_x v_y v_z ω_x ω_y ω_z` in the task
/// frame, one column per joint.
pub type Jacobian = SMatrix<f64, 6, JOINTS>;

/// One row of a modified Denavit–Hartenberg table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Twist `α_{i−1}` about the previous x axis (rad).
    pub alpha_rad: f64,
    /// Length `a_{i−1}` along the previous x axis (m).
    pub a_m: f64,
    /// Offset `d_i` along the joint axis (m).
    pub d_m: f64,
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// The PA-10-7C's modified DH table (see the module docs for its source).
pub const PA10_DH: [DhRow; JOINTS] = [
    DhRow { alpha_rad: 0.0, a_m: 0.0, d_m: 0.317 },
    DhRow { alpha_rad: -HALF_PI, a_m: 0.0, d_m: 0.0 },
    DhRow { alpha_rad: HALF_PI, a_m: 0.0, d_m: 0.450 },
    DhRow { alpha_rad: -HALF_PI, a_m: 0.0, d_m: 0.0 },
    DhRow { alpha_rad: HALF_PI, a_m: 0.0, d_m: 0.480 },
    DhRow { alpha_rad: -HALF_PI, a_m: 0.0, d_m: 0.0 },
    DhRow { alpha_rad: HALF_PI, a_m: 0.0, d_m: 0.070 },
];

/// What one joint may do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimit {
    /// Lowest angle (°), in [−360, 360] and below `max_deg`; the gate keeps `margin_deg` above it.
    pub min_deg: f64,
    /// Highest angle (°), in [−360, 360]; the gate keeps joints `margin_deg` below it.
    pub max_deg: f64,
    /// Largest finite-difference `|dq/dt|` the gate allows (°/s, > 0).
    pub max_speed_deg_s: f64,
    /// Largest finite-difference `|d²q/dt²|` the gate allows (°/s², > 0).
    pub max_accel_deg_s2: f64,
}

impl JointLimit {
    const fn symmetric(range_deg: f64, speed_deg_s: f64) -> Self {
        // full speed within 0.01 s (see the module docs)
        Self {
            min_deg: -range_deg,
            max_deg: range_deg,
            max_speed_deg_s: speed_deg_s,
            max_accel_deg_s2: speed_deg_s * 100.0,
        }
    }
}

/// A rigid placement: a translation and a rotation `Rz(yaw) · Ry(pitch) · Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Translation `(x, y, z)` (m).
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw about the fixed x, y, z axes (°), applied in that order.
    pub rpy_deg: [f64; 3],
}

impl Placement {
    /// The placement as an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        let rotation = UnitQuaternion::from_euler_angles(r, p, y);
        Isometry3::from_parts(Translation3::new(self.xyz_m[0], self.xyz_m[1], self.xyz_m[2]), rotation)
    }
}

/// The arm of a set-up: its joints' limits, where it stands in the task frame, where the
/// bottle's neck is on its flange, and what the gate demands of a joint path.
///
/// Every number has a range ([`ArmModel::validate`]); the defaults ([`ArmModel::pa10`]) are
/// the PA-10-7C of the module docs mounted as README "The PA-10's kinematics" explains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmModel {
    /// Limits of S1 … W2.
    pub joints: [JointLimit; JOINTS],
    /// The arm's base frame in the task frame (x forward, y to the side, z up).
    pub base: Placement,
    /// The neck frame in the flange frame (the neck frame is the task frame at `φ = 0`,
    /// rotated by `Rx(−φ)` when tilted).
    pub tool: Placement,
    /// The plane `x` of the task frame the neck moves in (m).
    pub plane_x_m: f64,
    /// The posture the redundancy is resolved towards (°).
    pub home_deg: Joints,
    /// How far inside its position limits every joint must stay (°).
    pub margin_deg: f64,
    /// Lowest allowed manipulability `√det(J Jᵀ)` of the neck's Jacobian (task frame).
    pub min_manipulability: f64,
    /// Largest position residual of an inverse-kinematics solution (m).
    pub tolerance_m: f64,
    /// Largest orientation residual of an inverse-kinematics solution (rad).
    pub tolerance_rad: f64,
}

impl Default for ArmModel {
    fn default() -> Self {
        Self::pa10()
    }
}

/// A number of an [`ArmModel`] that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("arm model field `{field}` = {value} is invalid: expected {expected}")]
pub struct ArmModelError {
    /// Path of the field (`joints[1].max_deg`, `tool.xyz_m[2]`).
    pub field: String,
    /// The value the field holds, in the unit its name carries (`_deg`, `_m`, `_rad`).
    pub value: f64,
    /// What a valid value looks like.
    pub expected: String,
}

/// Forward kinematics of one joint vector: every joint frame, the flange and the neck, in
/// the task frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    /// Frame `i` of the DH table (its z axis is joint `i`'s axis), S1 … W2.
    pub joints: [Isometry3<f64>; JOINTS],
    /// The flange (frame 7).
    pub flange: Isometry3<f64>,
    /// The bottle's neck: the flange frame composed with [`ArmModel::tool`].
    pub neck: Isometry3<f64>,
}

/// The best joints [`ArmModel::solve`] found and their residuals; see [`ArmModel::reached`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// The joints (rad), within the position limits.
    pub joints: Joints,
    /// Distance of their neck position from the target (m).
    pub residual_m: f64,
    /// Angle between their neck orientation and the target's (rad).
    pub residual_rad: f64,
    /// Gauss–Newton steps taken, at most [`MAX_ITERATIONS`].
    pub iterations: usize,
}

/// One sample of a joint path: the joints solved (or given) for it, how far their forward
/// kinematics lies from the sample's pose, and the manipulability there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    /// The joints (rad) of the sample (the best found when it is not reached).
    pub joints: Joints,
    /// Distance of the neck from the sample's position (m).
    pub residual_m: f64,
    /// Angle between the neck's orientation and the sample's `Rx(−φ)` (rad).
    pub residual_rad: f64,
    /// Manipulability at these joints.
    pub manipulability: f64,
}

/// A trajectory's joint path and what it asks of each joint: the gate's record of what it
/// checked ([`crate::session::safety::SafeTrajectory::joints`]), and what a hardware panel
/// shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointPath {
    /// Sample spacing (s) of the trajectory the path belongs to.
    pub dt_s: f64,
    /// The joints of every sample (rad).
    pub joints_rad: Vec<Joints>,
    /// Lowest angle of each joint over the path (°).
    pub low_deg: Joints,
    /// Highest angle of each joint over the path (°).
    pub high_deg: Joints,
    /// Smallest distance of each joint from its nearer limit over the path (°).
    pub margin_deg: Joints,
    /// Largest finite-difference `|speed|` of each joint (°/s).
    pub peak_speed_deg_s: Joints,
    /// Largest finite-difference `|acceleration|` of each joint (°/s²).
    pub peak_accel_deg_s2: Joints,
    /// Lowest manipulability over the path, and the sample where it is.
    pub min_manipulability: (f64, usize),
    /// The joint closest to a limit, and the sample where it is.
    pub worst: (usize, usize),
}

impl JointPath {
    /// The summary of a solved path (`samples` as `(t, y, z, φ)`, for their times).
    pub fn new(arm: &ArmModel, dt_s: f64, samples: &[[f64; 4]], path: &[PathSample]) -> Self {
        let mut out = Self {
            dt_s,
            joints_rad: path.iter().map(|p| p.joints).collect(),
            low_deg: [f64::INFINITY; JOINTS],
            high_deg: [f64::NEG_INFINITY; JOINTS],
            margin_deg: [f64::INFINITY; JOINTS],
            peak_speed_deg_s: [0.0; JOINTS],
            peak_accel_deg_s2: [0.0; JOINTS],
            min_manipulability: (f64::INFINITY, 0),
            worst: (0, 0),
        };
        let mut least = f64::INFINITY;
        for (i, p) in path.iter().enumerate() {
            if p.manipulability < out.min_manipulability.0 {
                out.min_manipulability = (p.manipulability, i);
            }
            for j in 0..JOINTS {
                let q = p.joints[j].to_degrees();
                out.low_deg[j] = out.low_deg[j].min(q);
                out.high_deg[j] = out.high_deg[j].max(q);
                let margin = (q - arm.joints[j].min_deg).min(arm.joints[j].max_deg - q);
                out.margin_deg[j] = out.margin_deg[j].min(margin);
                if margin < least {
                    least = margin;
                    out.worst = (j, i);
                }
                let (speed, accel) = joint_rates_deg(samples, path, i, j);
                if let Some(v) = speed {
                    out.peak_speed_deg_s[j] = out.peak_speed_deg_s[j].max(v.abs());
                }
                if let Some(a) = accel {
                    out.peak_accel_deg_s2[j] = out.peak_accel_deg_s2[j].max(a.abs());
                }
            }
        }
        out
    }
}

/// The finite-difference rates of joint `j` at sample `i` of a path, with the task-space
/// gate's formulas: the speed of the step from sample `i − 1` to `i` (°/s, from `i = 1`)
/// and the acceleration at sample `i − 1`, `(v_after − v_before) / ((t_{i} − t_{i−2}) / 2)`
/// (°/s², from `i = 2`). `samples` give the times `(t, …)`.
pub fn joint_rates_deg(samples: &[[f64; 4]], path: &[PathSample], i: usize, j: usize) -> (Option<f64>, Option<f64>) {
    let deg = |k: usize| path[k].joints[j].to_degrees();
    let speed = (i >= 1).then(|| (deg(i) - deg(i - 1)) / (samples[i][0] - samples[i - 1][0]));
    let accel = (i >= 2).then(|| {
        let (ta, tm, tb) = (samples[i - 2][0], samples[i - 1][0], samples[i][0]);
        let v_before = (deg(i - 1) - deg(i - 2)) / (tm - ta);
        let v_after = (deg(i) - deg(i - 1)) / (tb - tm);
        (v_after - v_before) / ((tb - ta) / 2.0)
    });
    (speed, accel)
}

/// The first joint whose angles in `a` and `b` differ by more than `tolerance_rad` (NaN
/// counts as more), and the difference `a − b` (rad): where a path's first joints are not
/// where the arm's are.
pub fn first_joint_apart(a: &Joints, b: &Joints, tolerance_rad: f64) -> Option<(usize, f64)> {
    (0..JOINTS).map(|j| (j, a[j] - b[j])).find(|(_, d)| d.is_nan() || d.abs() > tolerance_rad)
}

/// Most Gauss–Newton steps of one solve.
pub const MAX_ITERATIONS: usize = 100;
/// Largest change of any joint in one step (rad): keeps far targets from overshooting.
const MAX_STEP_RAD: f64 = 0.25;
/// Damping `λ²` of the pseudo-inverse (weighted units).
const DAMPING: f64 = 1e-14;
/// A solve stops when the pose error is below this (m, rad) and the last step below
/// [`STEP_DONE_RAD`].
const ERROR_DONE: f64 = 1e-10;
const STEP_DONE_RAD: f64 = 1e-6;
/// Residuals (m, rad) below which [`ArmModel::solve_anywhere`] stops restarting.
const CONVERGED: f64 = 1e-9;

impl ArmModel {
    /// The PA-10-7C of the module docs, mounted for the RAS pouring task.
    ///
    /// * Base at `(−0.84, −0.20, −0.35)` m in the task frame, upright: on the table the
    ///   glass stands on (its rim at z = −0.20 m), 0.84 m behind the neck's plane and level
    ///   with the middle of the workspace's y, so the shoulder (0.317 m above the base) is
    ///   level with the workspace and the wrist centre (0.19 m behind the neck) stays
    ///   0.65–0.73 m from the shoulder over the gate's box: the elbow bent 79–91°, in the
    ///   middle of the arm's 0.03–0.93 m reach. Closer bases (0.55 m) bend the elbow to
    ///   within a few degrees of E1's limit.
    /// * Tool: the neck 0.12 m ahead of the flange on its axis; the flange axis forward.
    /// * Home: the best of 1,500 inverse-kinematics solutions of the task's start pose from
    ///   random postures (largest distance from the joint limits, then manipulability),
    ///   rounded to degrees; from it every pose of the gate's default box is reached with
    ///   every joint at least 14° inside its range (`tests/kinematics.rs`).
    /// * Margin 5°, manipulability floor 0.02 (the box's lowest is 0.07), residuals 0.1 mm
    ///   and 0.001 rad.
    pub fn pa10() -> Self {
        let deg_s = |rad_s: f64| rad_s.to_degrees();
        Self {
            joints: [
                JointLimit::symmetric(177.0, deg_s(1.0)),
                JointLimit::symmetric(90.0, deg_s(1.0)),
                JointLimit::symmetric(174.0, deg_s(2.0)),
                JointLimit::symmetric(137.0, deg_s(2.0)),
                JointLimit::symmetric(255.0, 360.0),
                JointLimit::symmetric(165.0, 360.0),
                JointLimit::symmetric(255.0, 360.0),
            ],
            base: Placement { xyz_m: [-0.84, -0.20, -0.35], rpy_deg: [0.0, 0.0, 0.0] },
            // neck axes in the flange frame: x_N = z_F, y_N = −y_F, z_N = x_F
            tool: Placement { xyz_m: [0.0, 0.0, 0.12], rpy_deg: [180.0, -90.0, 0.0] },
            plane_x_m: 0.0,
            home_deg: [-44.0, 58.0, 75.0, 89.0, -163.0, 39.0, -70.0],
            margin_deg: 5.0,
            min_manipulability: 0.02,
            tolerance_m: 1e-4,
            tolerance_rad: 1e-3,
        }
    }

    /// Checks every number: limits finite with `min < max` inside ±360°, speeds and
    /// accelerations finite and > 0, placements finite (translations within ±10 m), the
    /// plane within ±10 m, the home posture inside the limits minus the margin, the margin
    /// in `[0, 45)`°, the manipulability floor finite and ≥ 0, the residuals in `(0, 0.01]`
    /// m and `(0, 0.1]` rad.
    pub fn validate(&self) -> Result<(), ArmModelError> {
        let err = |field: String, value: f64, expected: &str| ArmModelError { field, value, expected: expected.into() };
        let finite_in = |field: String, value: f64, lo: f64, hi: f64, expected: &str| {
            if value.is_finite() && value >= lo && value <= hi { Ok(()) } else { Err(err(field, value, expected)) }
        };
        for (i, j) in self.joints.iter().enumerate() {
            finite_in(format!("joints[{i}].min_deg"), j.min_deg, -360.0, 360.0, "in [-360, 360]°")?;
            finite_in(format!("joints[{i}].max_deg"), j.max_deg, -360.0, 360.0, "in [-360, 360]°")?;
            if j.min_deg >= j.max_deg {
                return Err(err(format!("joints[{i}].min_deg"), j.min_deg, "< max_deg"));
            }
            for (name, v) in [("max_speed_deg_s", j.max_speed_deg_s), ("max_accel_deg_s2", j.max_accel_deg_s2)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(err(format!("joints[{i}].{name}"), v, "finite and > 0"));
                }
            }
        }
        for (name, p) in [("base", &self.base), ("tool", &self.tool)] {
            for (k, v) in p.xyz_m.iter().enumerate() {
                finite_in(format!("{name}.xyz_m[{k}]"), *v, -10.0, 10.0, "in [-10, 10] m")?;
            }
            for (k, v) in p.rpy_deg.iter().enumerate() {
                finite_in(format!("{name}.rpy_deg[{k}]"), *v, -360.0, 360.0, "in [-360, 360]°")?;
            }
        }
        finite_in("plane_x_m".into(), self.plane_x_m, -10.0, 10.0, "in [-10, 10] m")?;
        if !(self.margin_deg.is_finite() && (0.0..45.0).contains(&self.margin_deg)) {
            return Err(err("margin_deg".into(), self.margin_deg, "in [0, 45)°"));
        }
        for (i, (h, j)) in self.home_deg.iter().zip(&self.joints).enumerate() {
            let (lo, hi) = (j.min_deg + self.margin_deg, j.max_deg - self.margin_deg);
            if !(h.is_finite() && *h >= lo && *h <= hi) {
                return Err(err(format!("home_deg[{i}]"), *h, "inside the joint's limits minus the margin"));
            }
        }
        if !(self.min_manipulability.is_finite() && self.min_manipulability >= 0.0) {
            return Err(err("min_manipulability".into(), self.min_manipulability, "finite and >= 0"));
        }
        if !(self.tolerance_m.is_finite() && self.tolerance_m > 0.0 && self.tolerance_m <= 0.01) {
            return Err(err("tolerance_m".into(), self.tolerance_m, "in (0, 0.01] m"));
        }
        if !(self.tolerance_rad.is_finite() && self.tolerance_rad > 0.0 && self.tolerance_rad <= 0.1) {
            return Err(err("tolerance_rad".into(), self.tolerance_rad, "in (0, 0.1] rad"));
        }
        Ok(())
    }

    /// The home posture (rad).
    pub fn home_rad(&self) -> Joints {
        self.home_deg.map(f64::to_radians)
    }

    /// Lowest and highest angle of joint `i` (rad).
    pub fn range_rad(&self, i: usize) -> (f64, f64) {
        (self.joints[i].min_deg.to_radians(), self.joints[i].max_deg.to_radians())
    }

    /// The neck pose the task asks for at `(y, z, φ)`: position `(plane_x_m, y, z)`,
    /// orientation `Rx(−φ)`.
    pub fn target(&self, y_m: f64, z_m: f64, phi_rad: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.plane_x_m, y_m, z_m),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -phi_rad),
        )
    }

    /// The task's `(y, z, φ)` of a neck pose, and how far that pose is from the task's
    /// form (distance from the plane (m), angle of the orientation from a pure x rotation
    /// (rad)).
    pub fn task_pose(&self, neck: &Isometry3<f64>) -> ([f64; 3], f64, f64) {
        let p = neck.translation.vector;
        let r = neck.rotation.to_rotation_matrix();
        // Rx(−φ) maps z to (0, sin φ, cos φ)
        let axis_z = r * Vector3::z();
        let phi = axis_z.y.atan2(axis_z.z);
        let off = (self.target(p.y, p.z, phi).rotation.inverse() * neck.rotation).angle();
        ([p.y, p.z, phi], (p.x - self.plane_x_m).abs(), off)
    }

    /// Every frame of the chain at `q`, in the task frame.
    pub fn forward(&self, q: &Joints) -> Frames {
        let mut t = self.base.isometry();
        let mut joints = [Isometry3::identity(); JOINTS];
        for (i, row) in PA10_DH.iter().enumerate() {
            t *= link(row, q[i]);
            joints[i] = t;
        }
        let flange = t;
        Frames { joints, flange, neck: flange * self.tool.isometry() }
    }

    /// The arm as a stick figure seen along x (the side view of the task's y–z plane): the
    /// base, the shoulder, the elbow, the wrist centre, the flange and the neck, `(y, z)`
    /// each (m).
    pub fn stick_yz(&self, q: &Joints) -> [[f64; 2]; 6] {
        let f = self.forward(q);
        let yz = |t: &Isometry3<f64>| [t.translation.vector.y, t.translation.vector.z];
        // frames 1, 3 and 5 sit at the base-to-shoulder, shoulder-to-elbow and
        // elbow-to-wrist offsets: the shoulder, the elbow, the wrist centre
        [yz(&self.base.isometry()), yz(&f.joints[0]), yz(&f.joints[2]), yz(&f.joints[4]), yz(&f.flange), yz(&f.neck)]
    }

    /// The neck pose at `q`, in the task frame.
    pub fn neck(&self, q: &Joints) -> Isometry3<f64> {
        self.forward(q).neck
    }

    /// The geometric Jacobian of the neck point at `q` (task frame).
    pub fn jacobian(&self, q: &Joints) -> Jacobian {
        jacobian_of(&self.forward(q))
    }

    /// `√det(J Jᵀ)` (Yoshikawa 1985) of the neck's Jacobian at `q`: 0 at a singularity.
    pub fn manipulability(&self, q: &Joints) -> f64 {
        manipulability_of(&self.jacobian(q))
    }

    /// Inverse kinematics of one neck pose from `seed` (see the module docs). Always
    /// returns the best joints found and their residuals; the caller decides whether the
    /// residuals are small enough.
    pub fn solve(&self, target: &Isometry3<f64>, seed: &Joints) -> IkSolution {
        self.solve_towards(target, seed, &self.home_rad())
    }

    /// [`ArmModel::solve`] with the redundancy resolved towards `rest` instead of home.
    pub fn solve_towards(&self, target: &Isometry3<f64>, seed: &Joints, rest: &Joints) -> IkSolution {
        self.solve_with_frames(target, seed, rest).0
    }

    /// [`ArmModel::solve_towards`], with the frames of the solution.
    fn solve_with_frames(&self, target: &Isometry3<f64>, seed: &Joints, rest: &Joints) -> (IkSolution, Frames) {
        let home = rest;
        let ranges: [(f64, f64); JOINTS] = std::array::from_fn(|i| self.range_rad(i));
        // W^{-1/2}: each joint's half range
        let scale = Vector7::from_fn(|i, _| 0.5 * (ranges[i].1 - ranges[i].0));
        let mut q = *seed;
        for (i, v) in q.iter_mut().enumerate() {
            *v = v.clamp(ranges[i].0, ranges[i].1);
        }
        let mut iterations = 0;
        let mut frames = self.forward(&q);
        let mut e = pose_error(target, &frames.neck);
        while iterations < MAX_ITERATIONS {
            let mut jw = jacobian_of(&frames);
            for (i, mut column) in jw.column_iter_mut().enumerate() {
                column *= scale[i];
            }
            let a = jw * jw.transpose() + Matrix6::identity() * DAMPING;
            let Some(chol) = a.cholesky() else { break };
            let u_task = jw.transpose() * chol.solve(&e);
            let z = Vector7::from_fn(|i, _| (home[i] - q[i]) / scale[i]);
            let u_null = z - jw.transpose() * chol.solve(&(jw * z));
            let mut dq = (u_task + u_null).component_mul(&scale);
            let largest = dq.amax();
            if largest > MAX_STEP_RAD {
                dq *= MAX_STEP_RAD / largest;
            }
            for i in 0..JOINTS {
                q[i] = (q[i] + dq[i]).clamp(ranges[i].0, ranges[i].1);
            }
            iterations += 1;
            frames = self.forward(&q);
            e = pose_error(target, &frames.neck);
            let converged = e.fixed_rows::<3>(0).norm() < ERROR_DONE && e.fixed_rows::<3>(3).norm() < ERROR_DONE;
            if converged && largest < STEP_DONE_RAD {
                break;
            }
        }
        let solution = IkSolution {
            joints: q,
            residual_m: e.fixed_rows::<3>(0).norm(),
            residual_rad: e.fixed_rows::<3>(3).norm(),
            iterations,
        };
        (solution, frames)
    }

    /// True when a solution's residuals are within the model's tolerances.
    pub fn reached(&self, s: &IkSolution) -> bool {
        s.residual_m <= self.tolerance_m && s.residual_rad <= self.tolerance_rad
    }

    /// [`ArmModel::solve`] from the home posture, then from up to `restarts` random
    /// postures inside the limits drawn from `rng` (each resolving the redundancy towards
    /// itself), until one has converged (residuals
    /// below 1e-9 m and rad); the best found otherwise.
    pub fn solve_anywhere(&self, target: &Isometry3<f64>, restarts: usize, rng: &mut Rng) -> IkSolution {
        use rand::RngExt;
        let mut best = self.solve(target, &self.home_rad());
        for _ in 0..restarts {
            if best.residual_m < CONVERGED && best.residual_rad < CONVERGED {
                break;
            }
            let seed: Joints = std::array::from_fn(|i| {
                let (lo, hi) = self.range_rad(i);
                rng.random_range(lo..=hi)
            });
            let s = self.solve_towards(target, &seed, &seed);
            if s.residual_m + s.residual_rad < best.residual_m + best.residual_rad {
                best = s;
            }
        }
        best
    }

    /// A given joint path against a task trajectory of samples `(t, y, z, φ)`: each
    /// sample's residual (forward kinematics of its joints against the sample's pose) and
    /// manipulability — what a receiver of joints checks instead of solving again.
    pub fn evaluate_path(&self, samples: &[[f64; 4]], joints: &[Joints]) -> Vec<PathSample> {
        samples
            .iter()
            .zip(joints)
            .map(|(s, q)| {
                let frames = self.forward(q);
                let e = pose_error(&self.target(s[1], s[2], s[3]), &frames.neck);
                PathSample {
                    joints: *q,
                    residual_m: e.fixed_rows::<3>(0).norm(),
                    residual_rad: e.fixed_rows::<3>(3).norm(),
                    manipulability: manipulability_of(&jacobian_of(&frames)),
                }
            })
            .collect()
    }

    /// Inverse kinematics of a task trajectory of samples `(t, y, z, φ)`: the first sample
    /// from the home posture, every later one warm-started from the one before, so the
    /// joint path is continuous. Unreached samples are kept (with their residuals) and the
    /// next one starts from them.
    pub fn solve_path(&self, samples: &[[f64; 4]]) -> Vec<PathSample> {
        let mut out = Vec::with_capacity(samples.len());
        let home = self.home_rad();
        let mut seed = home;
        for s in samples {
            let (sol, frames) = self.solve_with_frames(&self.target(s[1], s[2], s[3]), &seed, &home);
            seed = sol.joints;
            out.push(PathSample {
                joints: sol.joints,
                residual_m: sol.residual_m,
                residual_rad: sol.residual_rad,
                manipulability: manipulability_of(&jacobian_of(&frames)),
            });
        }
        out
    }
}

type Vector7 = SMatrix<f64, JOINTS, 1>;

/// `Rx(α) · Tx(a) · Rz(θ) · Tz(d)`.
fn link(row: &DhRow, theta_rad: f64) -> Isometry3<f64> {
    let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), row.alpha_rad);
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta_rad);
    // Rx(α) Tx(a) Rz(θ) Tz(d) = translation Rx(α)·(a, 0, 0) + Rx(α)Rz(θ)·(0, 0, d)
    let rotation = rx * rz;
    let translation = rx * Vector3::new(row.a_m, 0.0, 0.0) + rotation * Vector3::new(0.0, 0.0, row.d_m);
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

fn jacobian_of(frames: &Frames) -> Jacobian {
    let p = frames.neck.translation.vector;
    let mut j = Jacobian::zeros();
    for (i, f) in frames.joints.iter().enumerate() {
        let z = f.rotation * Vector3::z();
        let v = z.cross(&(p - f.translation.vector));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

fn manipulability_of(j: &Jacobian) -> f64 {
    // a NaN determinant stays NaN (f64::max would make it 0), and the gate refuses it
    let d = (j * j.transpose()).determinant();
    if d < 0.0 { 0.0 } else { d.sqrt() }
}

/// `(p_target − p, rotation vector of R_target · Rᵀ)`.
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// A rotation matrix's roll, pitch, yaw (°) as [`Placement::rpy_deg`] takes them.
pub fn rpy_deg_of(r: &Rotation3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zero_posture_stands_straight_up() {
        let arm = ArmModel { base: Placement { xyz_m: [0.0; 3], rpy_deg: [0.0; 3] }, ..ArmModel::pa10() };
        let f = arm.forward(&[0.0; JOINTS]);
        let p = f.flange.translation.vector;
        assert!((p - Vector3::new(0.0, 0.0, 1.317)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn the_default_tool_points_the_flange_forward_with_the_neck_frame_upright() {
        let r = ArmModel::pa10().tool.isometry().rotation.to_rotation_matrix();
        // neck x = flange z, neck z = flange x
        assert!((r * Vector3::x() - Vector3::z()).norm() < 1e-12, "{r}");
        assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12, "{r}");
    }

    #[test]
    fn the_default_model_is_valid_and_bad_numbers_are_named() {
        assert_eq!(ArmModel::pa10().validate(), Ok(()));
        let mut a = ArmModel::pa10();
        a.joints[3].max_speed_deg_s = 0.0;
        assert_eq!(a.validate().unwrap_err().field, "joints[3].max_speed_deg_s");
        let mut a = ArmModel::pa10();
        a.home_deg[1] = 89.0;
        assert_eq!(a.validate().unwrap_err().field, "home_deg[1]");
        let mut a = ArmModel::pa10();
        a.tool.xyz_m[2] = f64::NAN;
        assert_eq!(a.validate().unwrap_err().field, "tool.xyz_m[2]");
    }
}
