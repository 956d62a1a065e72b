//! Bad input never panics: random parameters, geometries and demonstrations either
//! work or give a typed error (proptest).

use pourlab::dmp::{Basis, DmpParams, DmpSet, DmpState, DofSpec, Order};
use pourlab::lfd::{FitMethod, fit_dof};
use pourlab::pouring::{PourGeometry, simulate};
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-1.0),
        -1e3..1e3f64,
        proptest::num::f64::ANY,
    ]
}

fn params() -> impl Strategy<Value = DmpParams> {
    (
        any_f64(),
        any_f64(),
        any_f64(),
        any_f64(),
        0usize..40,
        any_f64(),
        any_f64(),
        0usize..300,
        any::<bool>(),
        any_f64(),
    )
        .prop_map(|(k, d, alpha, tau_s, kernels, sigma_d, dt_s, steps, third, filter_h)| DmpParams {
            k,
            d,
            alpha,
            tau_s,
            kernels,
            sigma_d,
            dt_s,
            steps,
            order: if third { Order::Third } else { Order::Second },
            filter_h,
        })
}

proptest! {
    #[test]
    fn random_dmp_parameters_never_panic(p in params(), goal in any_f64(), w in any_f64()) {
        let set = DmpSet {
            params: p.clone(),
            dofs: vec![DofSpec { name: "y".into(), start: DmpState::at_rest(0.0), goal, weights: vec![w; p.kernels] }],
        };
        match set.rollout() {
            // a rollout that runs is finite, sample for sample
            Ok(tracks) => {
                prop_assert_eq!(tracks[0].len(), p.steps);
                prop_assert!(tracks[0].position.iter().all(|v| v.is_finite()), "a rollout returned non-finite positions");
            }
            // a refusal names what it refused
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.contains('`') || m.contains("not finite") || m.contains("goal") || m.contains("weight"), "{m}");
            }
        }
        if let Err(e) = Basis::new(&p) {
            prop_assert!(!e.name.is_empty());
        }
    }

    #[test]
    fn valid_parameters_give_finite_basis(
        k in 1.0..100.0f64, d in 0.0..20.0f64, alpha in 0.01..5.0f64, tau in 0.1..5.0f64,
        kernels in 1usize..30, sigma in 1e-5..0.5f64, steps in 2usize..400,
    ) {
        let p = DmpParams { k, d, alpha, tau_s: tau, kernels, sigma_d: sigma, dt_s: 0.01, steps, ..DmpParams::simulation() };
        let b = Basis::new(&p).unwrap();
        prop_assert!(b.activations().iter().all(|a| a.is_finite() && *a >= 0.0));
    }

    #[test]
    fn random_geometry_never_panics(r in any_f64(), neck in any_f64(), fill in any_f64(), dir in any_f64(), phi in any_f64()) {
        let g = PourGeometry { glass_radius_m: r, neck_radius_m: neck, fill_volume_m3: fill, pour_direction: dir, ..PourGeometry::simulation() };
        match simulate(&g, &[-0.25; 10], &[0.0; 10], &[phi; 10], 0.01) {
            // a valid geometry and finite tilt pour a trace that conserves the liquid
            Ok(tr) => {
                prop_assert!(g.validate().is_ok() && phi.is_finite());
                let total = tr.total_target() + tr.total_spill() + tr.remaining;
                prop_assert!((total - 1.0).abs() < 1e-9, "{total}");
                prop_assert!(tr.target.iter().chain(&tr.spill).all(|v| v.is_finite() && *v >= 0.0));
            }
            // anything else is refused, naming the parameter or the sample
            Err(e) => {
                prop_assert!(g.validate().is_err() || !phi.is_finite(), "refused a valid input: {e}");
                let m = e.to_string();
                prop_assert!(m.contains("parameter `") || m.contains("not finite"), "{m}");
            }
        }
    }

    #[test]
    fn pouring_conserves_mass_for_any_valid_trajectory(
        ys in proptest::collection::vec(-0.4..-0.1f64, 50),
        zs in proptest::collection::vec(-0.15..0.15f64, 50),
        phis in proptest::collection::vec(0.0..3.5f64, 50),
    ) {
        let tr = simulate(&PourGeometry::simulation(), &ys, &zs, &phis, 0.02).unwrap();
        let total = tr.total_target() + tr.total_spill() + tr.remaining;
        prop_assert!((total - 1.0).abs() < 1e-9);
        prop_assert!(tr.target.iter().chain(&tr.spill).all(|v| *v >= 0.0));
    }

    #[test]
    fn random_demonstrations_never_panic(pos in proptest::collection::vec(any_f64(), 0..40), third in any::<bool>()) {
        let p = DmpParams { steps: pos.len(), order: if third { Order::Third } else { Order::Second }, ..DmpParams::simulation() };
        for m in [FitMethod::LeastSquares, FitMethod::recursive(), FitMethod::LocallyWeighted] {
            let _ = fit_dof(&p, "y", &pos, m);
        }
    }
}
