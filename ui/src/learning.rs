//! The learning experiments of RAS / Humanoids: fig4, fig5, hoap3, compare.
//!
//! Runs are independent and spread over cores with rayon; every run draws its numbers
//! from `rng::stream(seed, run, trial)`, and results are collected in job order, so the
//! CSV is byte-identical for any number of threads.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use pourlab::experiments::learning::{self, Fig5Row, Hoap3Config, RunResult};
use pourlab::experiments::summary;
use pourlab::learn::schedule::ScheduleConfig;
use rayon::prelude::*;

use crate::plot::{COLORS, Panel, Series, init_font, panels_png};

/// Points of one plotted line.
type Points = Vec<(f64, f64)>;
/// A labelled, coloured line.
type NamedLine = (String, Points, RGBColor);

fn progress(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template("{msg:>8} [{bar:40}] {pos}/{len} runs {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Runs `jobs` (config, run index) in parallel, results in job order.
pub fn run_jobs(jobs: &[(ScheduleConfig, u64)], seed: u64, what: &str) -> Result<Vec<RunResult>> {
    let pb = progress(jobs.len(), what);
    let out: Result<Vec<RunResult>> = jobs
        .par_iter()
        .map(|(cfg, run)| {
            let r = learning::run(cfg, seed, *run).map_err(|e| anyhow!("run {run}: {e}"));
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    out
}

fn csv_writer(path: &Path) -> Result<csv::Writer<std::fs::File>> {
    csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))
}

fn fmt(v: Option<f64>) -> String {
    v.map(|c| format!("{c:.6}")).unwrap_or_default()
}

/// `fig4`: learning curves (A combined, C redundant) and trajectories before/after.
pub fn fig4(out: &Path, runs: usize, seed: u64) -> Result<String> {
    let panels = learning::fig4_panels();
    let jobs: Vec<(ScheduleConfig, u64)> =
        panels.iter().flat_map(|(_, cfg)| (0..runs as u64).map(move |r| (cfg.clone(), r))).collect();
    let results = run_jobs(&jobs, seed, "fig4")?;
    let mut w = csv_writer(&out.join("fig4.csv"))?;
    w.write_record(["panel", "run", "trial", "epoch", "kind", "cost"])?;
    let mut tw = csv_writer(&out.join("fig4_traj.csv"))?;
    tw.write_record(["panel", "stage", "t", "y", "z", "phi"])?;
    let mut summary_text = String::new();
    for (i, res) in results.iter().enumerate() {
        let (panel, _) = panels[i / runs];
        let run = i % runs;
        for t in &res.trials {
            w.write_record([
                panel.to_string(),
                run.to_string(),
                (t.index + 1).to_string(),
                (t.epoch + 1).to_string(),
                if t.stage.kind() == "test" { "test".into() } else { "explore".to_string() },
                fmt(t.cost),
            ])?;
        }
        if run == 0 {
            let dt = jobs[i].0.task.dmp.dt_s;
            let traj_panel = if panel == "A" { "B" } else { "D" };
            for (stage, tracks) in [("before", &res.before), ("after", &res.after)] {
                for s in 0..tracks[0].len() {
                    tw.write_record([
                        traj_panel.to_string(),
                        stage.to_string(),
                        format!("{:.4}", s as f64 * dt),
                        format!("{:.6}", tracks[0].position[s]),
                        format!("{:.6}", tracks[1].position[s]),
                        format!("{:.6}", tracks[2].position[s]),
                    ])?;
                }
            }
            let tests: Vec<String> =
                res.epoch_tests.iter().map(|c| c.map(|c| format!("{c:.3}")).unwrap_or("-".into())).collect();
            writeln!(summary_text, "panel {panel} run 0: test cost per epoch {}", tests.join(" "))?;
        }
    }
    w.flush()?;
    tw.flush()?;
    // figure: A, C learning curves of run 0; B, D trajectories
    let curve = |res: &RunResult| -> (Points, Points) {
        let all = res.trials.iter().map(|t| ((t.index + 1) as f64, t.cost.unwrap_or(f64::NAN))).collect();
        let tests = res
            .trials
            .iter()
            .filter(|t| t.stage.kind() == "test")
            .map(|t| ((t.index + 1) as f64, t.cost.unwrap_or(f64::NAN)))
            .collect();
        (all, tests)
    };
    let a = &results[0];
    let c = &results[runs];
    let (a_all, a_test) = curve(a);
    let (c_all, c_test) = curve(c);
    let dt = jobs[0].0.task.dmp.dt_s;
    let traj = |res: &RunResult, which: usize, stage_after: bool| -> Vec<(f64, f64)> {
        let tr = if stage_after { &res.after[which] } else { &res.before[which] };
        tr.position.iter().enumerate().map(|(s, p)| (s as f64 * dt, if which == 2 { *p / 10.0 } else { *p })).collect()
    };
    // one hue per DOF (y blue, z green, φ red), before learning light, after dark: six
    // entries, six colours
    const DOF_SHADES: [(&str, RGBColor, RGBColor); 3] = [
        ("y", RGBColor(120, 170, 230), RGBColor(20, 60, 160)),
        ("z", RGBColor(130, 210, 130), RGBColor(20, 110, 40)),
        ("phi/10", RGBColor(240, 150, 140), RGBColor(170, 20, 20)),
    ];
    let mut traj_series = Vec::new();
    for res in [a, c] {
        let mut v = Vec::new();
        for (which, (name, light, dark)) in DOF_SHADES.iter().enumerate() {
            v.push((format!("{name} before (light)"), traj(res, which, false), *light));
            v.push((format!("{name} after (dark)"), traj(res, which, true), *dark));
        }
        traj_series.push(v);
    }
    fn lines<'a>(all: &'a [(f64, f64)], tests: &'a [(f64, f64)]) -> Vec<Series<'a>> {
        vec![
            Series { label: "all trials".into(), points: all, color: COLORS[0], dots: false },
            Series { label: "noise-free test".into(), points: tests, color: COLORS[1], dots: true },
        ]
    }
    fn traj_panel(series: &[NamedLine]) -> Vec<Series<'_>> {
        series.iter().map(|(n, p, c)| Series { label: n.clone(), points: p, color: *c, dots: false }).collect()
    }
    let panels_fig = vec![
        Panel {
            title: "A: goal (y, z) + shape (φ), PI²".into(),
            x_label: "trial".into(),
            y_label: "cost (eq. 13)".into(),
            series: lines(&a_all, &a_test),
        },
        Panel {
            title: "B: trajectories before (light) / after (dark) learning, run 0".into(),
            x_label: "t [s]".into(),
            y_label: "y, z [m]; φ/10 [rad]".into(),
            series: traj_panel(&traj_series[0]),
        },
        Panel {
            title: "C: redundant (3 goals + 3 weight sets)".into(),
            x_label: "trial".into(),
            y_label: "cost (eq. 13)".into(),
            series: lines(&c_all, &c_test),
        },
        Panel {
            title: "D: trajectories before (light) / after (dark), redundant, run 0".into(),
            x_label: "t [s]".into(),
            y_label: "y, z [m]; φ/10 [rad]".into(),
            series: traj_panel(&traj_series[1]),
        },
    ];
    panels_png(&out.join("fig4.png"), &panels_fig, 2, 1400, 900)?;
    Ok(summary_text)
}

/// The value function as a heat map with its gradient field and the path of goals
/// (Humanoids Fig. 5–7), from [`pourlab::learn::vfa::Vfa::field`].
pub fn value_field_png(path: &Path, vfa: &pourlab::learn::vfa::Vfa, title: &str) -> Result<()> {
    init_font();
    // the core's view model: the same numbers and arrow scaling the GUI and TUI draw
    let field = pourlab::session::view::FieldView::of(vfa, 40, None);
    let (nx, ny) = (field.xs.len(), field.ys.len());
    let (x0, x1) = (field.xs[0], field.xs[nx - 1]);
    let (y0, y1) = (field.ys[0], field.ys[ny - 1]);
    let vmax = field.v_max.max(1e-12);
    crate::plot::ensure_writable(path)?;
    let root = BitMapBackend::new(path, (900, 820)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(field.x_label).y_desc(field.y_label).draw().map_err(|e| anyhow!("{e}"))?;
    let [dx, dy] = field.cell;
    chart
        .draw_series(field.values.iter().enumerate().map(|(k, v)| {
            let (x, y) = (field.xs[k % nx], field.ys[k / nx]);
            let u = (v / vmax).clamp(0.0, 1.0);
            let color = RGBColor((255.0 - 200.0 * u) as u8, (255.0 - 120.0 * u) as u8, 255);
            Rectangle::new([(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)], color.filled())
        }))
        .map_err(|e| anyhow!("{e}"))?;
    for (o, t) in &field.arrows {
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(o[0], o[1]), (t[0], t[1])], COLORS[0].stroke_width(1))))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(std::iter::once(Circle::new((t[0], t[1]), 2, COLORS[0].filled())))
            .map_err(|e| anyhow!("{e}"))?;
    }
    let goals: Vec<(f64, f64)> = vfa.path().iter().map(|g| (g[0], g.get(1).copied().unwrap_or(0.0))).collect();
    // one element per segment: plotters' mitred joins spike where a thick polyline turns back
    chart
        .draw_series(goals.windows(2).map(|w| PathElement::new(vec![w[0], w[1]], COLORS[1].stroke_width(2))))
        .map_err(|e| anyhow!("{e}"))?
        .label("goals tried")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLORS[1].stroke_width(2)));
    chart.draw_series(goals.iter().map(|p| Circle::new(*p, 3, COLORS[1].filled()))).map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// `fig5`: test-cost statistics of the ten rows after 3/6/9 epochs (NAC 2/4/6).
pub fn fig5(out: &Path, runs: usize, seed: u64) -> Result<String> {
    let rows = learning::fig5_rows();
    let jobs: Vec<(ScheduleConfig, u64)> =
        rows.iter().flat_map(|r| (0..runs as u64).map(move |i| (r.config.clone(), i))).collect();
    let results = run_jobs(&jobs, seed, "fig5")?;
    let mut w = csv_writer(&out.join("fig5.csv"))?;
    w.write_record(["row", "label", "run", "epoch", "test_cost"])?;
    for (i, res) in results.iter().enumerate() {
        let row = &rows[i / runs];
        for (e, c) in res.epoch_tests.iter().enumerate() {
            w.write_record([
                row.row.to_string(),
                row.label.clone(),
                (i % runs).to_string(),
                (e + 1).to_string(),
                fmt(*c),
            ])?;
        }
    }
    w.flush()?;
    let mut text = String::new();
    writeln!(
        text,
        "row | label | median [q1, q3] of test cost after each snapshot epoch | runs ≤ 0.5 at the end | median trials to cost ≤ 0.1"
    )?;
    let mut hist_panels: Vec<(String, Vec<f64>)> = Vec::new();
    for (ri, row) in rows.iter().enumerate() {
        let rs = &results[ri * runs..(ri + 1) * runs];
        let mut cells = Vec::new();
        for &snap in &row.snapshots {
            let costs: Vec<f64> = rs.iter().filter_map(|r| r.epoch_tests.get(snap - 1).copied().flatten()).collect();
            let q = summary::quartiles(&costs);
            cells.push(format!("{snap}: {:.3} [{:.3}, {:.3}]", q.1, q.0, q.2));
            hist_panels.push((format!("row {} after {snap}: median {:.2}", row.row, q.1), costs));
        }
        let last = row.snapshots[2];
        let ok = rs.iter().filter(|r| r.epoch_tests.get(last - 1).copied().flatten().is_some_and(|c| c <= 0.5)).count();
        let reach: Vec<f64> = rs.iter().filter_map(|r| summary::trials_to_reach(r, 0.1).map(|t| t as f64)).collect();
        let reach_text = if reach.len() * 2 > rs.len() {
            format!(
                "{:.0} ({} of {} runs reach it)",
                summary::quartiles_padded(&reach, rs.len()).1,
                reach.len(),
                rs.len()
            )
        } else {
            format!("— ({} of {} runs reach it)", reach.len(), rs.len())
        };
        writeln!(text, "{} | {} | {} | {ok}/{} | {reach_text}", row.row, row.label, cells.join(" | "), rs.len())?;
    }
    let caption = format!(
        "RAS Fig. 5 in the pouring model: test cost (eq. 13) of {runs} runs (seed {seed}) after 3, 6, 9 epochs (NAC: 2, 4, 6); bins of 0.1; red bar = all runs with cost ≥ 2"
    );
    histograms_png(&out.join("fig5.png"), &rows, &hist_panels, &caption)?;
    let skipped: usize = results.iter().map(|r| r.skipped_updates.len()).sum();
    if skipped > 0 {
        writeln!(
            text,
            "note: {skipped} learner updates were skipped (degenerate epochs; see RunResult::skipped_updates)"
        )?;
    }
    Ok(text)
}

fn histograms_png(path: &Path, rows: &[Fig5Row], panels: &[(String, Vec<f64>)], caption: &str) -> Result<()> {
    init_font();
    crate::plot::ensure_writable(path)?;
    let root = BitMapBackend::new(path, (1200, 30 + 180 * rows.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (header, body) = root.split_vertically(30);
    header
        .draw(&Text::new(caption.to_string(), (10, 8), ("sans-serif", 15).into_font().color(&BLACK)))
        .map_err(|e| anyhow!("{e}"))?;
    let areas = body.split_evenly((rows.len(), 3));
    // bins of 0.1 up to 2, then one bin for everything ≥ 2
    let edges: Vec<f64> = (0..=20).map(|i| i as f64 * 0.1).collect();
    for ((title, costs), area) in panels.iter().zip(areas.iter()) {
        let mut counts = vec![0u32; edges.len()];
        for c in costs {
            let b = ((c / 0.1).floor() as usize).min(edges.len() - 1);
            counts[b] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1);
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 13))
            .margin(4)
            .x_label_area_size(30)
            .y_label_area_size(38)
            .build_cartesian_2d(0.0..2.2f64, 0u32..top + 1)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_labels(6)
            .y_labels(3)
            .x_label_formatter(&|v| if *v >= 1.95 { "≥ 2".into() } else { format!("{v:.1}") })
            .x_desc("test cost (eq. 13)")
            .y_desc("runs")
            .label_style(("sans-serif", 10))
            .axis_desc_style(("sans-serif", 11))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &n)| {
                let x0 = i as f64 * 0.1;
                let color = if i == counts.len() - 1 { COLORS[1] } else { COLORS[2] };
                Rectangle::new([(x0, 0), (x0 + 0.1, n)], color.filled())
            }))
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// `hoap3`: Humanoids goal-only learning on the eq. 13 plane.
pub fn hoap3(out: &Path, runs: usize, seed: u64) -> Result<String> {
    let cfg = Hoap3Config::default();
    let pb = progress(runs, "hoap3");
    let results: Result<Vec<Vec<Vec<f64>>>> = (0..runs as u64)
        .into_par_iter()
        .map(|r| {
            let res = learning::hoap3_run(&cfg, seed, r).map_err(|e| anyhow!("run {r}: {e}"));
            pb.inc(1);
            res
        })
        .collect();
    pb.finish_and_clear();
    let results = results?;
    let mut w = csv_writer(&out.join("hoap3.csv"))?;
    w.write_record(["run", "trial", "attempt", "reward"])?;
    for (r, trials) in results.iter().enumerate() {
        for (t, attempts) in trials.iter().enumerate() {
            for (a, reward) in attempts.iter().enumerate() {
                w.write_record([r.to_string(), (t + 1).to_string(), (a + 1).to_string(), format!("{reward:.6}")])?;
            }
        }
    }
    w.flush()?;
    let per_trial: Vec<(f64, f64)> = (0..cfg.trials)
        .map(|t| {
            let v: Vec<f64> = results.iter().flat_map(|r| r[t].iter().copied()).collect();
            ((t + 1) as f64, v.iter().sum::<f64>() / v.len().max(1) as f64)
        })
        .collect();
    let seqs: Vec<Vec<(f64, f64)>> = results
        .iter()
        .take(10)
        .map(|r| r.iter().flatten().enumerate().map(|(i, v)| ((i + 1) as f64, *v)).collect())
        .collect();
    let mut series: Vec<Series<'_>> = seqs
        .iter()
        .enumerate()
        .map(|(i, s)| Series { label: format!("run {i}"), points: s, color: COLORS[2 + i % 4], dots: false })
        .collect();
    series.truncate(4);
    let panels = [
        Panel {
            title: "Reward of successive attempts (runs 0–3)".into(),
            x_label: "attempt".into(),
            y_label: "poured into glass (fraction)".into(),
            series,
        },
        Panel {
            title: format!("Mean reward per exploratory path over {runs} runs"),
            x_label: "path (8 attempts)".into(),
            y_label: "mean reward".into(),
            series: vec![Series {
                label: "HOAP-3 plane (eq. 13)".into(),
                points: &per_trial,
                color: COLORS[1],
                dots: false,
            }],
        },
    ];
    // the PA-10 variant (Humanoids Fig. 7–8): goal-only learning of (y, z) in the pouring model
    let pa10 = learning::pa10_goal_only();
    let jobs: Vec<(ScheduleConfig, u64)> = (0..runs as u64).map(|r| (pa10.clone(), r)).collect();
    let pa10_runs = run_jobs(&jobs, seed, "pa10")?;
    let mut w = csv_writer(&out.join("hoap3_pa10.csv"))?;
    w.write_record(["run", "trial", "attempt", "reward"])?;
    let per_path = pa10.explore_trials + 1;
    let mut pa10_means = vec![(0.0, 0usize); pa10.epochs];
    for (r, res) in pa10_runs.iter().enumerate() {
        for t in &res.trials {
            let reward = t.reward.unwrap_or(f64::NAN);
            w.write_record([
                r.to_string(),
                (t.epoch + 1).to_string(),
                (t.index % per_path + 1).to_string(),
                format!("{reward:.6}"),
            ])?;
            if reward.is_finite() {
                pa10_means[t.epoch].0 += reward;
                pa10_means[t.epoch].1 += 1;
            }
        }
    }
    w.flush()?;
    let pa10_curve: Vec<(f64, f64)> =
        pa10_means.iter().enumerate().map(|(e, (s, n))| ((e + 1) as f64, s / (*n).max(1) as f64)).collect();
    let mut panels = panels.into_iter().collect::<Vec<_>>();
    panels[1].series.push(Series {
        label: "PA-10 y–z (pouring model)".into(),
        points: &pa10_curve,
        color: COLORS[2],
        dots: false,
    });
    panels_png(&out.join("hoap3.png"), &panels, 1, 900, 800)?;
    if let Some(vfa) = pa10_runs.first().and_then(|r| r.vfa.as_ref()) {
        value_field_png(
            &out.join("hoap3_field.png"),
            vfa,
            "PA-10 goal learning: value function V (blue), grad V (arrows), goals tried (run 0)",
        )?;
    }
    let mut text = String::new();
    for ((t, m), (_, p)) in per_trial.iter().zip(&pa10_curve) {
        writeln!(text, "path {t:.0}: mean reward HOAP-3 plane {m:.3}, PA-10 y–z {p:.3}")?;
    }
    Ok(text)
}

/// The test cost `compare` measures sample efficiency against.
const REACH_COST: f64 = 0.1;

/// `compare`: every shape learner on the combined task with the same seeds; per method
/// the final test cost and the trials to a test cost ≤ 0.1 (median over runs, runs that
/// never get there counted as never; and how many runs reach it), also in
/// `compare_summary.csv`.
pub fn compare(out: &Path, runs: usize, seed: u64) -> Result<String> {
    let methods = learning::compare_methods();
    let jobs: Vec<(ScheduleConfig, u64)> =
        methods.iter().flat_map(|(_, cfg)| (0..runs as u64).map(move |r| (cfg.clone(), r))).collect();
    let results = run_jobs(&jobs, seed, "compare")?;
    let mut w = csv_writer(&out.join("compare.csv"))?;
    w.write_record(["method", "run", "trial", "test_cost"])?;
    let mut sw = csv_writer(&out.join("compare_summary.csv"))?;
    sw.write_record([
        "method",
        "runs",
        "trials",
        "median_final_cost",
        "q1_final_cost",
        "q3_final_cost",
        "median_trials_to_cost_0.1",
        "runs_reaching_cost_0.1",
    ])?;
    let mut text = String::new();
    let mut curves = Vec::new();
    for (mi, (name, _)) in methods.iter().enumerate() {
        let rs = &results[mi * runs..(mi + 1) * runs];
        let mut by_epoch: Vec<(f64, Vec<f64>)> = Vec::new();
        for (ri, res) in rs.iter().enumerate() {
            for (e, (trial, cost)) in summary::test_trials(res).into_iter().enumerate() {
                w.write_record([name.to_string(), ri.to_string(), trial.to_string(), fmt(cost)])?;
                if by_epoch.len() <= e {
                    by_epoch.push((trial as f64, Vec::new()));
                }
                if let Some(c) = cost {
                    by_epoch[e].1.push(c);
                }
            }
        }
        let curve: Vec<(f64, f64)> = by_epoch.iter().map(|(t, c)| (*t, summary::quartiles(c).1)).collect();
        let last =
            by_epoch.last().map(|(t, c)| (*t, summary::quartiles(c))).unwrap_or((0.0, (f64::NAN, f64::NAN, f64::NAN)));
        let (reach_median, reached) = summary::reach_over_runs(rs, REACH_COST);
        let reach_text = match reach_median {
            Some(m) => format!("{m:.0}"),
            None => "never (median)".into(),
        };
        writeln!(
            text,
            "{name}: median test cost {:.3} [{:.3}, {:.3}] after {:.0} trials; trials to test cost ≤ {REACH_COST}: {reach_text} ({reached} of {} runs reach it)",
            last.1.1,
            last.1.0,
            last.1.2,
            last.0,
            rs.len()
        )?;
        sw.write_record([
            name.to_string(),
            rs.len().to_string(),
            format!("{:.0}", last.0),
            format!("{:.6}", last.1.1),
            format!("{:.6}", last.1.0),
            format!("{:.6}", last.1.2),
            reach_median.map_or_else(|| "never".into(), |m| format!("{m:.1}")),
            reached.to_string(),
        ])?;
        curves.push((name.to_string(), curve));
    }
    w.flush()?;
    sw.flush()?;
    let series: Vec<Series<'_>> = curves
        .iter()
        .enumerate()
        .map(|(i, (n, c))| Series { label: n.clone(), points: c, color: COLORS[i + 1], dots: false })
        .collect();
    panels_png(
        &out.join("compare.png"),
        &[Panel {
            title: format!("Median test cost over {runs} runs (combined goal + shape)"),
            x_label: "trial".into(),
            y_label: "cost (eq. 13)".into(),
            series,
        }],
        1,
        900,
        550,
    )?;
    Ok(text)
}

/// `fig6` / `fig7` / `fig8`: the robot experiments through the session state machine.
pub fn robot_figure(out: &Path, name: &str, runs: usize, seed: u64) -> Result<String> {
    use pourlab::experiments::robot::{self, RobotPanel};
    let panels: Vec<RobotPanel> = match name {
        "fig6" => robot::fig6(),
        "fig7" => robot::fig7(),
        _ => {
            let demo_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sessions/demo-human.csv");
            let demo = crate::demo::read_demo(&demo_path)
                .or_else(|_| crate::demo::read_demo(Path::new("sessions/demo-human.csv")))
                .context("reading the human demonstration sessions/demo-human.csv")?;
            let steps = pourlab::session::config::robot_schedule().task.dmp.steps;
            let cols: Vec<Vec<f64>> = demo
                .columns
                .iter()
                .map(|c| pourlab::lfd::resample_uniform(&demo.t, c, steps).map(|(_, v)| v))
                .collect::<Result<_, _>>()?;
            let [y, z, phi]: [Vec<f64>; 3] =
                cols.try_into().map_err(|_| anyhow!("the demonstration needs exactly the columns t,y,z,phi"))?;
            robot::fig8(Some([y, z, phi]))?
        }
    };
    let jobs: Vec<(usize, u64)> = (0..panels.len()).flat_map(|p| (0..runs as u64).map(move |r| (p, r))).collect();
    let pb = progress(jobs.len(), name);
    let results: Result<Vec<robot::PanelRun>> = jobs
        .par_iter()
        .map(|(p, r)| {
            let res = robot::run_panel(&panels[*p], seed.wrapping_mul(7919).wrapping_add(*r))
                .map_err(|e| anyhow!("panel {}: {e}", panels[*p].panel));
            pb.inc(1);
            res
        })
        .collect();
    pb.finish_and_clear();
    let results = results?;
    let mut w = csv_writer(&out.join(format!("{name}.csv")))?;
    w.write_record(["panel", "run", "trial", "epoch", "kind", "cost_g", "rejected"])?;
    let mut text = String::new();
    let mut curves: Vec<(String, Points, Points)> = Vec::new();
    for (i, res) in results.iter().enumerate() {
        let (p, r) = jobs[i];
        let panel = &panels[p];
        let mut epoch_offset = 0;
        let mut stage_start = 0;
        let mut all = Vec::new();
        let mut tests = Vec::new();
        for len in &res.stage_lengths {
            let stage_trials = &res.trials[stage_start..stage_start + len];
            for (k, t) in stage_trials.iter().enumerate() {
                let n = stage_start + k + 1;
                let kind = if t.stage.map(|s| s.kind()) == Some("test") { "test" } else { "explore" };
                let cost = if robot::is_gap(t) { None } else { t.cost_g };
                w.write_record([
                    panel.panel.to_string(),
                    r.to_string(),
                    n.to_string(),
                    (epoch_offset + t.epoch + 1).to_string(),
                    kind.to_string(),
                    fmt(cost),
                    robot::is_gap(t).to_string(),
                ])?;
                all.push((n as f64, cost.unwrap_or(f64::NAN)));
                if kind == "test" {
                    tests.push((n as f64, cost.unwrap_or(f64::NAN)));
                }
            }
            epoch_offset += stage_trials.iter().map(|t| t.epoch + 1).max().unwrap_or(0);
            stage_start += len;
        }
        if r == 0 {
            let test_text: Vec<String> =
                tests.iter().map(|(_, c)| if c.is_finite() { format!("{c:.0}") } else { "-".into() }).collect();
            let gaps = res.trials.iter().filter(|t| robot::is_gap(t)).count();
            writeln!(
                text,
                "{name} {}: {} — test cost per epoch (g) {} — {gaps} gaps from rejected readings",
                panel.panel,
                panel.label,
                test_text.join(" ")
            )?;
            curves.push((format!("{}: {}", panel.panel, panel.label), all, tests));
        }
    }
    w.flush()?;
    let panels_fig: Vec<Panel<'_>> = curves
        .iter()
        .map(|(title, all, tests)| Panel {
            title: title.clone(),
            x_label: "trial".into(),
            y_label: "spilled [g] (eq. 14)".into(),
            series: vec![
                Series {
                    label: "all trials (gaps: rejected readings)".into(),
                    points: all,
                    color: COLORS[0],
                    dots: false,
                },
                Series { label: "noise-free test".into(), points: tests, color: COLORS[1], dots: true },
            ],
        })
        .collect();
    let cols = if panels_fig.len() > 1 { 2 } else { 1 };
    let rows = panels_fig.len().div_ceil(cols) as u32;
    panels_png(&out.join(format!("{name}.png")), &panels_fig, cols, 700 * cols as u32, 380 * rows)?;
    Ok(text)
}
