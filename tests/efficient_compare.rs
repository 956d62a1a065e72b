//! The README's "Fewer pours" figures, pinned: `pourlab experiment compare --runs 20
//! --seed 1` for the paper's PI² and for PI²-CMA — final median test cost, trials to a
//! test cost ≤ 0.1 and runs reaching it — against the goal (median ≤ 24, 20 of 20 runs),
//! which the median meets and the runs miss.

use pourlab::experiments::learning::{self, RunResult};
use pourlab::experiments::summary;

const RUNS: u64 = 20;
const SEED: u64 = 1;

fn method(name: &str) -> Vec<RunResult> {
    let (_, cfg) = learning::efficient_methods().into_iter().find(|(n, _)| *n == name).expect("a compare row");
    (0..RUNS).map(|r| learning::run(&cfg, SEED, r).unwrap()).collect()
}

fn figures(runs: &[RunResult]) -> (f64, Option<f64>, usize) {
    let last: Vec<f64> = runs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
    let (reach, reached) = summary::reach_over_runs(runs, 0.1);
    (summary::quartiles(&last).1, reach, reached)
}

#[test]
fn pi2_cma_halves_the_final_cost_and_reaches_it_in_two_thirds_of_the_trials() {
    let (paper_final, paper_reach, paper_runs) = figures(&method("pi2"));
    let (final_cost, reach, runs) = figures(&method(learning::EFFICIENT));
    assert_eq!((format!("{paper_final:.3}"), paper_reach, paper_runs), ("0.086".into(), Some(36.0), 15));
    assert_eq!((format!("{final_cost:.3}"), reach, runs), ("0.026".into(), Some(24.0), 18));
    // the goal: the median is met, the runs are not (README says so)
    assert!(reach.is_some_and(|m| m <= 24.0));
    assert!(runs < RUNS as usize, "20 of 20 would meet the goal; the README says it is missed");
}

#[test]
fn the_ablations_are_what_the_readme_says() {
    let rows = [
        ("pi2-cma, no adaptation", "0.026", Some(32.0), 18),
        ("pi2-cma, no reuse", "0.042", Some(28.0), 19),
        ("pi2-cma, neither", "0.052", Some(32.0), 19),
        ("pibb-cma", "0.040", Some(44.0), 13),
        ("pi2-cma, goal by cma", "0.027", Some(44.0), 16),
    ];
    for (name, final_cost, reach, runs) in rows {
        let (f, m, n) = figures(&method(name));
        assert_eq!((format!("{f:.3}").as_str(), m, n), (final_cost, reach, runs), "{name}");
    }
}
