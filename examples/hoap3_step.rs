//! Is the HOAP-3 step of `experiment hoap3` (2 cm per attempt; the paper gives none)
//! tuned to seed 1? Runs the two-phase goal learning on the HOAP-3 plane with steps of
//! 1 … 3 cm under seeds 1–5 (20 runs each; seed 1 is the one the step was chosen on,
//! 2–5 are held out), and the PA-10 plane at its step under the same seeds. Prints per
//! step and seed the mean reward of paths 3–10 (HOAP-3) or 8–10 (PA-10) — the best
//! sampled reward on both planes is 1.000, so these are also fractions of it — and how
//! many of the 20 runs are high (≥ 0.8) in *every* path from the 3rd, the paper's
//! single-experiment reading of "the rewards starting with the 3rd trial were always
//! high". `cargo run --release --example hoap3_step` (README, "Results").

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::dmp::Order;
use pourlab::experiments::hoap3::{self, PlaneConfig, UniformDemo};

const RUNS: u64 = 20;
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
const STEPS_M: [f64; 5] = [0.01, 0.015, 0.02, 0.025, 0.03];

/// `sessions/demo-pour.csv`, resampled onto uniform time as the binary does.
fn demo() -> Result<UniformDemo, String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/sessions/demo-pour.csv");
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().ok_or("empty demonstration")?.split(',').map(str::to_string).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (n, line) in lines.enumerate() {
        for (c, v) in cols.iter_mut().zip(line.split(',')) {
            c.push(v.trim().parse().map_err(|e| format!("{path}:{}: {e}", n + 2))?);
        }
    }
    let samples = cols[0].len();
    let mut dt_s = 0.0;
    let mut columns = Vec::new();
    for (name, c) in header.iter().zip(&cols).skip(1) {
        let (dt, v) = pourlab::lfd::resample_uniform(&cols[0], c, samples).map_err(|e| e.to_string())?;
        dt_s = dt;
        columns.push((name.clone(), v));
    }
    Ok(UniformDemo { dt_s, columns })
}

/// Per run, the mean reward of each path.
fn path_means(cfg: &PlaneConfig, pour: &pourlab::two_phase::PourMovement, seed: u64) -> Result<Vec<Vec<f64>>, String> {
    (0..RUNS)
        .map(|r| {
            let run = hoap3::run_plane(cfg, pour, seed, r).map_err(|e| e.to_string())?;
            Ok(run.rewards.iter().map(|p| p.iter().sum::<f64>() / p.len().max(1) as f64).collect())
        })
        .collect()
}

/// Mean over runs of the paths `from..=to` (1-based), and the runs ≥ 0.8 in every path
/// from the 3rd.
fn summarise(means: &[Vec<f64>], from: usize, to: usize) -> (f64, usize) {
    let per_run: Vec<f64> =
        means.iter().map(|m| m[from - 1..to].iter().sum::<f64>() / (to - from + 1) as f64).collect();
    let high = means.iter().filter(|m| m[2..].iter().all(|&v| v >= 0.8)).count();
    (per_run.iter().sum::<f64>() / per_run.len() as f64, high)
}

fn main() -> Result<(), String> {
    let demo = demo()?;
    let pour = hoap3::pour_movement(&demo, Order::Third).map_err(|e| e.to_string())?;
    println!("HOAP-3 plane: mean reward of paths 3–10 over {RUNS} runs [runs ≥ 0.8 in every path from the 3rd]");
    println!("| step | {} | mean of seeds 2–5 |", SEEDS.map(|s| format!("seed {s}")).join(" | "));
    println!("| --- |{}", " --- |".repeat(SEEDS.len() + 1));
    for step_m in STEPS_M {
        let mut cfg = PlaneConfig::hoap3();
        cfg.vfa.step_m = step_m;
        let mut cells = Vec::new();
        let mut held_out = Vec::new();
        for seed in SEEDS {
            let (mean, high) = summarise(&path_means(&cfg, &pour, seed)?, 3, 10);
            cells.push(format!("{mean:.3} [{high}]"));
            if seed != 1 {
                held_out.push(mean);
            }
        }
        let held = held_out.iter().sum::<f64>() / held_out.len() as f64;
        println!("| {:.1} cm | {} | {held:.3} |", step_m * 100.0, cells.join(" | "));
    }
    let cfg = PlaneConfig::pa10();
    let mut cells = Vec::new();
    for seed in SEEDS {
        let (mean, _) = summarise(&path_means(&cfg, &pour, seed)?, 8, 10);
        cells.push(format!("{mean:.3}"));
    }
    println!(
        "PA-10 plane (step {:.1} cm): mean reward of paths 8–10 per seed: {}",
        cfg.vfa.step_m * 100.0,
        cells.join(", ")
    );
    Ok(())
}
