//! How far the sample-efficient learner is from the robot goal, and whether other settings
//! of it close the gap: fig7-efficient's set-up (the simulated PA-10 and scale through the
//! session machine, grams, ±10 g noise, false zeros rejected as gaps) with B's settings
//! changed, 20 runs per session seed. The measure is the true cost of each run's last test
//! within a third of the paper's 72 trials (24): the grams that truly did not reach the
//! glass (spilled or left in the bottle), before the scale's noise, from the simulator
//! (`PanelRun::true_cost_g`; no learner sees it), rejected readings included (the pour
//! happened whatever the scale reported).
//!
//! ```text
//! cargo run --release --example robot_search -- random 200 7    # ≈ 5 min on 2 cores
//! echo "sigma=58.9,gamma=1.05" | SEEDS=1,2,3,4,5 cargo run --release --example robot_search -- stdin
//! ```
//!
//! `random N G`: N settings drawn with the core's seeded RNG (generator seed G; ranges in
//! `random_setting`); `stdin`: one setting per line, `key=value` pairs joined by commas
//! (keys in `apply`, applied in order: a later key that sets the same field wins, and
//! `gc_*` need `goal_cma` before them, `gp_*` need `gp=1`). The session seeds are 11–19 unless `SEEDS` says otherwise, so the
//! figures' seed 1 and the held-out 2–5 stay out of a search. It first prints the paper's
//! learner (A, fig7 A) and B as shipped with the verdict on the goal (`robot::RobotGoal`),
//! then one tab-separated line per setting. Each line: the runs whose last test within 24
//! trials truly costs more than 15 g, the runs with no test poured by then (every one
//! refused by the safety checks); within 24, 28, 36 and 72 trials the median (mean) true
//! cost of the last test poured; the runs above 15 g at the end; the median trials (every
//! trial counted) to the first test that truly costs at most 5 g, and the runs that get
//! there; then the setting. With `PER_RUN` set, each setting's line is followed by the
//! verdict on the robot goal against A (`RobotGoal`'s sentence), the
//! true cost of every run's last test within 24 trials with the goal it poured at, and by
//! what replaying the trial with the lowest |reading| among the first 23 would pour (`-`
//! for a run without one; runs in the order of `SEEDS`, 20 per seed); with `TRACE=R`, by
//! run R's first 28 trials (R counts from 0 in that order, so with `SEEDS=2,3,4,5` run 34
//! is seed 3's run 14; each line: the trial and epoch, both from 0, its kind, goal,
//! reading and true cost).

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::experiments::{robot, summary};
use pourlab::learn::gp_goal::GpGoalConfig;
use pourlab::learn::pibb_cma::PiBBCmaConfig;
use pourlab::learn::schedule::{GoalLearning, RestartFromBest, ScheduleConfig, ShapeConfig};
use pourlab::rng;
use std::io::BufRead;

const RUNS: u64 = 20;

fn tests(panel: &robot::RobotPanel, seeds: &[u64]) -> Result<Vec<robot::PanelRun>, String> {
    let one =
        |seed: u64, r: u64| robot::run_panel(panel, seed.wrapping_mul(7919).wrapping_add(r)).map_err(|e| e.to_string());
    let jobs: Vec<(u64, u64)> = seeds.iter().flat_map(|&s| (0..RUNS).map(move |r| (s, r))).collect();
    // contiguous chunks, one per available core, joined in order
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = jobs.len().div_ceil(threads).max(1);
    let parts: Vec<Result<Vec<robot::PanelRun>, String>> = std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .chunks(chunk)
            .map(|part| s.spawn(move || part.iter().map(|&(a, b)| one(a, b)).collect::<Result<Vec<_>, _>>()))
            .collect();
        handles.into_iter().map(|h| h.join().map_err(|_| "a worker thread panicked".to_string())?).collect()
    });
    let mut out = Vec::with_capacity(jobs.len());
    for part in parts {
        out.extend(part?);
    }
    Ok(out)
}

/// The true cost of each run's last test poured within `trials` (runs without one left out).
fn last_within(runs: &[robot::PanelRun], trials: usize) -> Vec<f64> {
    runs.iter().filter_map(|r| r.last_true_test_within(trials)).collect()
}

fn median_mean(c: &[f64]) -> String {
    let (median, mean) = summary::median_and_mean(c);
    format!("{median:.1} ({mean:.1})")
}

fn line(runs: &[robot::PanelRun]) -> String {
    let within = last_within(runs, 24);
    let above = |c: &[f64]| c.iter().filter(|c| **c > 15.0).count();
    let cols: Vec<String> = [24, 28, 36, 72].iter().map(|n| median_mean(&last_within(runs, *n))).collect();
    // the operator's count: pours (every trial) until the first test that truly costs at most 5 g
    let first: Vec<f64> =
        runs.iter().map(|r| r.trials_to_true_test_at_most(5.0).map_or(f64::INFINITY, |n| n as f64)).collect();
    let reaching = first.iter().filter(|n| n.is_finite()).count();
    format!(
        "{}\t{}\t{}\t{}\t≤ 5 g after {} trials ({reaching}/{})",
        above(&within),
        runs.len() - within.len(),
        cols.join("\t"),
        above(&last_within(runs, usize::MAX)),
        summary::quartiles(&first).1,
        runs.len()
    )
}

/// Per run, in order, the true cost of its last test within 24 trials and the goal it
/// poured at (`-` for a run with none).
fn per_run(runs: &[robot::PanelRun]) -> String {
    let one = |run: &robot::PanelRun| -> Option<String> {
        let test = run.tests_within(24).filter(|t| t.true_cost_g.is_some()).last()?;
        let g = run.trials[test.trials_used - 1].goal;
        Some(format!("{:.1}@({:.3},{:.3})", test.true_cost_g?, g[0], g[1]))
    };
    runs.iter().map(|r| one(r).unwrap_or_else(|| "-".into())).collect::<Vec<_>>().join(" ")
}

/// The median (mean) over runs, then per run in order, of the true cost of the trial among
/// its first 23 whose accepted reading is the lowest in |cost|: what replaying it as the
/// 24th would pour (`-` for a run without an accepted reading).
fn best_read(runs: &[robot::PanelRun]) -> String {
    let best: Vec<Option<f64>> = runs
        .iter()
        .map(|run| {
            run.trials
                .iter()
                .zip(&run.true_cost_g)
                .take(23)
                .filter(|(tr, _)| !robot::is_gap(tr))
                .filter_map(|(tr, c)| Some((tr.cost_g?.abs(), (*c)?)))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|x| x.1)
        })
        .collect();
    let found: Vec<f64> = best.iter().flatten().copied().collect();
    let each: Vec<String> = best.iter().map(|c| c.map_or("-".into(), |c| format!("{c:.1}"))).collect();
    format!("{} per run {}", median_mean(&found), each.join(" "))
}

/// Sets `key` of B's schedule to `value`.
fn apply(b: &mut ScheduleConfig, key: &str, value: f64) -> Result<(), String> {
    match key {
        "epochs" => b.epochs = value as usize,
        "goal_epochs" => b.goal_epochs = value as usize,
        "ratio" => b.sequential_ratio = value,
        "restart" if value == 0.0 => b.restart = RestartFromBest::Off,
        "restart" if value == 1.0 => b.restart = RestartFromBest::WeightsAndFinalGoal,
        "restart" => return Err(format!("restart={value}: 0 (off) or 1 (from the best test)")),
        "step" => b.vfa.step_m = value,
        "random_p" => b.vfa.random_p = value,
        "mu" => b.vfa.mu = value,
        "smoothing" => b.vfa.smoothing = value,
        "step_decay" => b.vfa.step_decay = value,
        "decay_after" => b.vfa.step_decay_after = value as usize,
        "vsigma" => b.vfa.sigma_m = value,
        // the papers' goal learning (RAS Table 1's VFA for 6 epochs) instead of the learner's own
        "papers_goal" if value != 0.0 => {
            b.vfa = pourlab::learn::vfa::VfaConfig::default();
            b.goal_epochs = 6;
        }
        "papers_goal" => {}
        // the goal by CMA with this initial σ (m): compare's "pi2-cma, goal by cma" row for
        // σ 0.02 with B's 6 explorations per epoch
        "goal_cma" => {
            let trials = b.shape.trials_per_epoch() - 1;
            b.goal_learning = GoalLearning::Cma(PiBBCmaConfig {
                sigma: value,
                sigma_min: 0.002,
                sigma_max: 0.05_f64.max(value),
                reuse: 0,
                trials,
                ..PiBBCmaConfig::default()
            });
        }
        // the goal by CMA's other settings (after `goal_cma`)
        "gc_h" | "gc_gamma" | "gc_rate" | "gc_min" | "gc_max" | "gc_floor" | "gc_reuse" => {
            let GoalLearning::Cma(c) = &mut b.goal_learning else {
                return Err(format!("`{key}` needs goal_cma first"));
            };
            match key {
                "gc_h" => c.h = value,
                "gc_gamma" => c.gamma = value,
                "gc_rate" => c.covariance_rate = value,
                "gc_min" => c.sigma_min = value,
                "gc_max" => c.sigma_max = value,
                "gc_floor" => c.relative_floor = value,
                _ => c.reuse = value as usize,
            }
        }
        // the goal by the GP model (`gp=1`), then its settings
        "gp" if value != 0.0 => b.goal_learning = GoalLearning::Gp(GpGoalConfig::default()),
        "gp" => {}
        "gp_ls" | "gp_rho" | "gp_noise" | "gp_beta" | "gp_bdecay" | "gp_radius" | "gp_grid" => {
            let GoalLearning::Gp(c) = &mut b.goal_learning else {
                return Err(format!("`{key}` needs gp=1 first"));
            };
            match key {
                "gp_ls" => c.length_m = value,
                "gp_rho" => c.forget = value,
                "gp_noise" => c.noise = value,
                "gp_beta" => c.beta = value,
                "gp_bdecay" => c.beta_decay = value,
                "gp_radius" => c.radius_m = value,
                _ => c.grid_m = value,
            }
        }
        // the first this many epochs learn the goal alone (the shape's explorations and a
        // test each, no shape noise); from then on the goal stays where they left it and
        // only the shape is learned, for the rest of B's epochs
        "goal_first" => {
            let n = value as usize;
            if n == 0 || n >= b.epochs {
                return Err(format!("goal_first={value}: in [1, {}) (B's epochs)", b.epochs));
            }
            b.mode = pourlab::learn::schedule::Mode::GoalThenShape;
            b.goal_epochs = n;
            b.explore_trials = b.shape.trials_per_epoch() - 1;
        }
        // no goal learning: the shape alone, at a goal given by hand (m)
        "fixed_goal_y" | "fixed_goal_z" => {
            b.mode = pourlab::learn::schedule::Mode::ShapeOnly;
            b.task.initial_goal[usize::from(key == "fixed_goal_z")] = value;
        }
        _ => {
            let ShapeConfig::Pi2Cma(c) = &mut b.shape else { return Err("B is not PI²-CMA".into()) };
            match key {
                "sigma" => c.sigma = value,
                "gamma" => c.gamma = value,
                "c" => c.c = value,
                "smin" => c.sigma_min = value,
                "smax" => c.sigma_max = value,
                "rate" => c.adapt_rate = value,
                "reuse" => c.reuse = value as usize,
                "trials" => c.trials = value as usize,
                "mirrored" => c.mirrored = value != 0.0,
                _ => return Err(format!("unknown key `{key}`")),
            }
        }
    }
    Ok(())
}

/// One random setting: 2–8 explorations per epoch (mirrored or not), epochs filling the
/// paper's 72 trials, σ 25–90 with its range, γ, c, reuse, the adaptation rate, the VFA's
/// step, random-step probability, μ, smoothing, decay and kernel width, the goal epochs,
/// the ratio of sequential selection.
fn random_setting(r: &mut rng::Rng) -> String {
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng::uniform(r);
    let trials: f64 = [2.0, 4.0, 4.0, 6.0, 6.0, 8.0][u(0.0, 6.0) as usize % 6];
    let mirrored = u(0.0, 1.0) < 2.0 / 3.0;
    let epochs = (72.0 / (trials + 1.0)).floor();
    let sigma = u(25.0, 90.0);
    let (smin, smax) = (sigma * u(0.4, 1.0), sigma * u(1.0, 1.6));
    let c = [5.0, 10.0, 15.0, 20.0][u(0.0, 4.0) as usize % 4];
    let reuse = u(0.0, 4.0).floor().min(3.0);
    let goal_epochs = u(2.0, epochs + 1.0).floor().min(epochs);
    let ratio = [0.0, 0.0, 0.2, 0.4, 0.6][u(0.0, 5.0) as usize % 5];
    format!(
        "trials={trials},mirrored={},epochs={epochs},sigma={sigma:.1},smin={smin:.1},smax={smax:.1},gamma={:.2},c={c},\
         reuse={reuse},rate={:.2},step={:.4},random_p={:.2},mu={:.2},smoothing={:.2},step_decay={:.2},decay_after={},\
         vsigma={:.3},goal_epochs={goal_epochs},ratio={ratio}",
        u8::from(mirrored),
        u(0.6, 2.0),
        u(0.2, 1.0),
        u(0.004, 0.025),
        u(0.0, 0.5),
        u(0.4, 0.95),
        u(0.5, 1.5),
        u(0.7, 1.0),
        u(0.0, 4.0).floor().min(3.0),
        u(0.01, 0.04),
    )
}

fn main() -> Result<(), String> {
    let seeds: Vec<u64> = std::env::var("SEEDS")
        .unwrap_or_else(|_| "11,12,13,14,15,16,17,18,19".into())
        .split(',')
        .map(|s| s.parse().map_err(|e| format!("SEEDS: {s}: {e}")))
        .collect::<Result<_, _>>()?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let settings: Vec<String> = match args.first().map(String::as_str) {
        Some("random") => {
            let n: usize = args.get(1).and_then(|s| s.parse().ok()).ok_or("random N G: N")?;
            let g: u64 = args.get(2).and_then(|s| s.parse().ok()).ok_or("random N G: G")?;
            let mut r = rng::seeded(g);
            (0..n).map(|_| random_setting(&mut r)).collect()
        }
        Some("stdin") => std::io::stdin().lock().lines().collect::<Result<_, _>>().map_err(|e| e.to_string())?,
        _ => return Err("usage: robot_search random N G | stdin".into()),
    };
    let trace: Option<usize> = match std::env::var("TRACE") {
        Ok(v) => Some(v.parse().map_err(|e| format!("TRACE={v}: {e}"))?),
        Err(_) => None,
    };
    let panels = robot::fig7_efficient();
    println!(
        "seeds {seeds:?}, {RUNS} runs each; runs above 15 g and without a test within 24 trials; true cost (g) \
         of the last test within 24 / 28 / 36 / 72 trials; runs above 15 g at the end; trials to a test ≤ 5 g"
    );
    let (a, b) = (tests(&panels[0], &seeds)?, tests(&panels[1], &seeds)?);
    println!("A (paper)\t{}", line(&a));
    println!("B (shipped)\t{}", line(&b));
    println!("{}", robot::RobotGoal::measure(&a, &b).sentence());
    for s in settings {
        let mut panel = panels[1].clone();
        let b = &mut panel.stages[0].schedule;
        for kv in s.split(',').filter(|kv| !kv.trim().is_empty()) {
            let (k, v) = kv.split_once('=').ok_or(format!("`{kv}`: not key=value"))?;
            let v: f64 = v.trim().parse().map_err(|e| format!("`{kv}`: {e}"))?;
            apply(b, k.trim(), v)?;
        }
        match tests(&panel, &seeds) {
            Ok(t) => {
                println!("{}\t{s}", line(&t));
                if std::env::var_os("PER_RUN").is_some() {
                    println!("  {}", robot::RobotGoal::measure(&a, &t).sentence());
                    println!("  per run, the last test within 24 (g at goal y, z in m; `-`: none): {}", per_run(&t));
                    println!("  best-read replayed (g; `-`: no accepted reading): {}", best_read(&t));
                }
                if let Some(r) = trace {
                    let run = t.get(r).ok_or(format!("TRACE={r}: only {} runs (0-based)", t.len()))?;
                    for (i, tr) in run.trials.iter().enumerate().take(28) {
                        println!(
                            "  {i:2} e{} {:>8} goal ({:+.4}, {:+.4}) read {:?} true {:.1}",
                            tr.epoch,
                            tr.stage.map_or("-", |s| s.kind()),
                            tr.goal[0],
                            tr.goal[1],
                            tr.cost_g.filter(|_| !robot::is_gap(tr)).map(|c| (c * 10.0).round() / 10.0),
                            run.true_cost_g[i].unwrap_or(f64::NAN)
                        );
                    }
                }
            }
            Err(e) => println!("refused\t{e}\t{s}"),
        }
    }
    Ok(())
}
