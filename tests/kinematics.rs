//! The PA-10-7C model: forward kinematics against the cited DH table evaluated
//! independently (4×4 matrices, the textbook formula) and against postures worked out by
//! hand, the Jacobian against finite differences, inverse-kinematics round trips, and the
//! reach over a box around the task's workspace.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use nalgebra::{Isometry3, Matrix4, Vector3};
use pourlab::kinematics::{ArmModel, JOINTS, Joints, Placement};
use pourlab::rng;
use rand::RngExt;

/// The OpenBionics table (`modelMitsubishiPA10.m`, "Actual" lengths with the 0.317 m base
/// height): (α_{i−1}, a_{i−1}, d_i).
const TABLE: [(f64, f64, f64); 7] = [
    (0.0, 0.0, 0.317),
    (-std::f64::consts::FRAC_PI_2, 0.0, 0.0),
    (std::f64::consts::FRAC_PI_2, 0.0, 0.45),
    (-std::f64::consts::FRAC_PI_2, 0.0, 0.0),
    (std::f64::consts::FRAC_PI_2, 0.0, 0.48),
    (-std::f64::consts::FRAC_PI_2, 0.0, 0.0),
    (std::f64::consts::FRAC_PI_2, 0.0, 0.07),
];

/// Craig's modified DH matrix, written out element by element (Craig, *Introduction to
/// Robotics*, eq. 3.6).
fn craig(alpha: f64, a: f64, d: f64, theta: f64) -> Matrix4<f64> {
    let (ca, sa, ct, st) = (alpha.cos(), alpha.sin(), theta.cos(), theta.sin());
    Matrix4::new(ct, -st, 0.0, a, st * ca, ct * ca, -sa, -sa * d, st * sa, ct * sa, ca, ca * d, 0.0, 0.0, 0.0, 1.0)
}

fn flange_by_table(q: &Joints) -> Matrix4<f64> {
    TABLE.iter().zip(q).fold(Matrix4::identity(), |t, (&(al, a, d), &th)| t * craig(al, a, d, th))
}

fn at_origin() -> ArmModel {
    ArmModel { base: Placement { xyz_m: [0.0; 3], rpy_deg: [0.0; 3] }, ..ArmModel::pa10() }
}

fn random_joints(arm: &ArmModel, inside_deg: f64, r: &mut pourlab::rng::Rng) -> Joints {
    std::array::from_fn(|i| {
        let (lo, hi) = arm.range_rad(i);
        let m = inside_deg.to_radians();
        r.random_range(lo + m..=hi - m)
    })
}

#[test]
fn forward_kinematics_matches_the_cited_table_and_postures_worked_out_by_hand() {
    let arm = at_origin();
    let d = std::f64::consts::FRAC_PI_2;
    // (joints, flange position by hand (m))
    let by_hand: [(Joints, [f64; 3]); 5] = [
        ([0.0; JOINTS], [0.0, 0.0, 1.317]),
        // S2 = 90°: the straight arm leans forward, horizontal at shoulder height
        ([0.0, d, 0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.317]),
        // E1 = 90°: the forearm and hand point forward from the elbow
        ([0.0, 0.0, 0.0, d, 0.0, 0.0, 0.0], [0.55, 0.0, 0.767]),
        // S1 = 90° turns that to +y
        ([d, 0.0, 0.0, d, 0.0, 0.0, 0.0], [0.0, 0.55, 0.767]),
        // W1 = 90°: only the 0.07 m flange bends
        ([0.0, 0.0, 0.0, 0.0, 0.0, d, 0.0], [0.07, 0.0, 1.247]),
    ];
    for (q, p) in by_hand {
        let got = arm.forward(&q).flange.translation.vector;
        assert!((got - Vector3::from(p)).norm() < 1e-9, "{q:?}: {got} vs {p:?}");
    }
    let mut r = rng::seeded(11);
    for _ in 0..200 {
        let q = random_joints(&arm, 0.0, &mut r);
        let m = flange_by_table(&q);
        let f = arm.forward(&q).flange.to_homogeneous();
        assert!((m - f).abs().max() < 1e-9, "{q:?}:\n{m}\n{f}");
    }
}

#[test]
fn the_jacobian_is_the_derivative_of_the_neck_pose() {
    let arm = ArmModel::pa10();
    let mut r = rng::seeded(12);
    let h = 1e-6;
    for _ in 0..200 {
        let q = random_joints(&arm, 1.0, &mut r);
        let j = arm.jacobian(&q);
        let n0 = arm.neck(&q);
        for k in 0..JOINTS {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let (np, nm): (Isometry3<f64>, Isometry3<f64>) = (arm.neck(&qp), arm.neck(&qm));
            let v = (np.translation.vector - nm.translation.vector) / (2.0 * h);
            let w = ((np.rotation * nm.rotation.inverse()).scaled_axis()) / (2.0 * h);
            assert!((v - j.fixed_view::<3, 1>(0, k)).norm() < 1e-7, "joint {k} at {q:?}");
            assert!((w - j.fixed_view::<3, 1>(3, k)).norm() < 1e-7, "joint {k} at {q:?}");
        }
        // manipulability is √det(J Jᵀ)
        let m = (j * j.transpose()).determinant().sqrt();
        assert!((arm.manipulability(&q) - m).abs() < 1e-12);
        let _ = n0;
    }
    // straight up, S2 and the wrist aligned: singular
    assert!(arm.manipulability(&[0.0; JOINTS]) < 1e-9);
}

#[test]
fn inverse_kinematics_round_trips_ten_thousand_random_reachable_poses() {
    let arm = ArmModel::pa10();
    let mut r = rng::seeded(13);
    let (mut restarted, mut worst_m, mut worst_rad) = (0, 0.0_f64, 0.0_f64);
    for n in 0..10_000 {
        let q = random_joints(&arm, 2.0, &mut r);
        let target = arm.neck(&q);
        let s = arm.solve_anywhere(&target, 200, &mut r);
        let got = arm.neck(&s.joints);
        let dm = (got.translation.vector - target.translation.vector).norm();
        let drad = (got.rotation.inverse() * target.rotation).angle();
        assert!(dm < 1e-6 && drad < 1e-6, "pose {n} from {q:?}: {dm} m, {drad} rad");
        for i in 0..JOINTS {
            let (lo, hi) = arm.range_rad(i);
            assert!(s.joints[i] >= lo && s.joints[i] <= hi, "pose {n}: joint {i}");
        }
        if arm.solve(&target, &arm.home_rad()).residual_m > arm.tolerance_m {
            restarted += 1;
        }
        worst_m = worst_m.max(dm);
        worst_rad = worst_rad.max(drad);
    }
    println!("10000 round trips: worst {worst_m:.1e} m, {worst_rad:.1e} rad; {restarted} needed a restart");
}

/// The reach over a box around the task's workspace: every pose of the gate's box (y ∈
/// [−0.45, 0], z ∈ [−0.2, 0.2], φ ∈ [0, 7π/9]) is reached from the home posture; in a box
/// twice as large some are not, and the test prints the fraction (README, "The PA-10's
/// kinematics").
#[test]
fn the_gate_box_is_inside_the_reach_and_the_unreachable_fraction_around_it_is_reported() {
    let arm = ArmModel::pa10();
    let phi_max = 7.0 * std::f64::consts::PI / 9.0;
    let mut r = rng::seeded(14);
    let (mut worst_margin_deg, mut worst_manip) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..2000 {
        let (y, z, phi) = (r.random_range(-0.45..=0.0), r.random_range(-0.2..=0.2), r.random_range(0.0..=phi_max));
        let s = arm.solve(&arm.target(y, z, phi), &arm.home_rad());
        assert!(arm.reached(&s), "({y}, {z}, {phi}) not reached: {s:?}");
        for i in 0..JOINTS {
            let (lo, hi) = arm.range_rad(i);
            worst_margin_deg = worst_margin_deg.min((s.joints[i] - lo).min(hi - s.joints[i]).to_degrees());
        }
        worst_manip = worst_manip.min(arm.manipulability(&s.joints));
    }
    assert!(worst_margin_deg > arm.margin_deg, "{worst_margin_deg}");
    assert!(worst_manip > arm.min_manipulability, "{worst_manip}");
    let (mut unreached, n) = (0, 2000);
    for _ in 0..n {
        let (y, z, phi) = (r.random_range(-0.9..=0.45), r.random_range(-0.6..=0.6), r.random_range(-0.5..=3.0));
        let s = arm.solve_anywhere(&arm.target(y, z, phi), 10, &mut r);
        if !arm.reached(&s) {
            unreached += 1;
        }
    }
    let fraction = unreached as f64 / n as f64;
    println!(
        "gate box: 2000/2000 reached, worst joint margin {worst_margin_deg:.1}°, lowest manipulability \
         {worst_manip:.3}; box y [-0.9, 0.45] z [-0.6, 0.6] phi [-0.5, 3.0]: {:.1} % unreachable",
        100.0 * fraction
    );
    assert!(fraction > 0.0 && fraction < 0.9, "{fraction}");
}
