//! Does NAC fail in the pouring model because of its step size? Runs fig5 row 7 (NAC,
//! combined, 6 epochs, 20 runs, seed 1) with learning-rate probing intervals up to 1000×
//! the paper's [0.1, 1] and a larger σ_N. `cargo run --release --example nac_scale`
//! (README, "Results").

use pourlab::experiments::learning;
use pourlab::learn::nac::NacConfig;
use pourlab::learn::schedule::{ScheduleConfig, ShapeConfig};
fn main() {
    for (lo, hi, sigma) in
        [(0.1, 1.0, 10.0), (1.0, 10.0, 10.0), (10.0, 100.0, 10.0), (100.0, 1000.0, 10.0), (10.0, 100.0, 30.0)]
    {
        let cfg = ScheduleConfig {
            shape: ShapeConfig::Nac(NacConfig { gamma_min: lo, gamma_max: hi, sigma, ..NacConfig::default() }),
            epochs: 6,
            ..ScheduleConfig::default()
        };
        let mut f: Vec<f64> = (0..20).map(|r| learning::run(&cfg, 1, r).unwrap().epoch_tests[5].unwrap()).collect();
        f.sort_by(f64::total_cmp);
        println!("gamma [{lo}, {hi}] sigma {sigma}: median {:.3} q1 {:.3} q3 {:.3}", f[10], f[5], f[15]);
    }
}
