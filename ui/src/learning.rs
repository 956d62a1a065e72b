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
use pourlab::experiments::learning::{self, Fig5Row, RunResult};
use pourlab::experiments::summary;
use pourlab::learn::schedule::ScheduleConfig;
use rayon::prelude::*;

use crate::plot::{
    COLORS, LegendEntry, Mark, Panel, Series, draw_legend, experiment_caption, figure, finish, panels_png,
};

/// Points of one plotted line.
type Points = Vec<(f64, f64)>;
/// A labelled, coloured line with its mark.
type NamedLine = (String, Points, RGBColor, Mark);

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
    // one colour per DOF (y blue, z green, φ red), one line style per stage (before
    // dashed, after solid)
    const DOF_COLOURS: [(&str, RGBColor); 3] =
        [("y", RGBColor(31, 119, 180)), ("z", RGBColor(44, 160, 44)), ("φ/10", RGBColor(214, 39, 40))];
    let mut traj_series = Vec::new();
    for res in [a, c] {
        let mut v = Vec::new();
        for (which, (name, colour)) in DOF_COLOURS.iter().enumerate() {
            v.push((format!("{name} before"), traj(res, which, false), *colour, Mark::Dashed));
            v.push((format!("{name} after"), traj(res, which, true), *colour, Mark::Line));
        }
        traj_series.push(v);
    }
    fn lines<'a>(all: &'a [(f64, f64)], tests: &'a [(f64, f64)]) -> Vec<Series<'a>> {
        vec![
            Series { label: "all trials".into(), points: all, color: COLORS[0], mark: Mark::Line },
            Series { label: "noise-free test".into(), points: tests, color: COLORS[1], mark: Mark::Dots },
        ]
    }
    fn traj_panel(series: &[NamedLine]) -> Vec<Series<'_>> {
        series.iter().map(|(n, p, c, m)| Series { label: n.clone(), points: p, color: *c, mark: *m }).collect()
    }
    let panels_fig = vec![
        Panel {
            title: "A: goal (y, z) + shape (φ), PI²".into(),
            x_label: "trial".into(),
            y_label: "cost (eq. 13)".into(),
            series: lines(&a_all, &a_test),
        },
        Panel {
            title: "B: trajectories before (dashed) / after (solid) learning, run 0".into(),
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
            title: "D: trajectories before (dashed) / after (solid), redundant, run 0".into(),
            x_label: "t [s]".into(),
            y_label: "y, z [m]; φ/10 [rad]".into(),
            series: traj_panel(&traj_series[1]),
        },
    ];
    panels_png(&out.join("fig4.png"), &panels_fig, 2, (1500, 900), &experiment_caption("fig4", runs, Some(seed)))?;
    Ok(summary_text)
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
            hist_panels.push((format!("{} {}, after {snap}: median {:.2}", row.row, row.label, q.1), costs));
        }
        let last = row.snapshots[2];
        let ok = rs.iter().filter(|r| r.epoch_tests.get(last - 1).copied().flatten().is_some_and(|c| c <= 0.5)).count();
        let reach: Vec<f64> = rs.iter().filter_map(|r| summary::trials_to_reach(r, 0.1).map(|t| t as f64)).collect();
        let reach_text = if reach.len() * 2 > rs.len() {
            // a median of whole trials is whole or half: shown as it is, never rounded
            format!("{} ({} of {} runs reach it)", summary::quartiles_padded(&reach, rs.len()).1, reach.len(), rs.len())
        } else {
            format!("— ({} of {} runs reach it)", reach.len(), rs.len())
        };
        writeln!(text, "{} | {} | {} | {ok}/{} | {reach_text}", row.row, row.label, cells.join(" | "), rs.len())?;
    }
    let title = format!(
        "RAS Fig. 5 in the pouring model: test cost (eq. 13) of {runs} runs (seed {seed}) after 3, 6, 9 epochs (NAC: 2, 4, 6); bins of 0.1; red bar = all runs with cost ≥ 2"
    );
    histograms_png(&out.join("fig5.png"), &rows, &hist_panels, &title, &experiment_caption("fig5", runs, Some(seed)))?;
    let skipped: usize = results.iter().map(|r| r.skipped_updates.len()).sum();
    if skipped > 0 {
        writeln!(
            text,
            "note: {skipped} learner updates were skipped (degenerate epochs; see RunResult::skipped_updates)"
        )?;
    }
    Ok(text)
}

fn histograms_png(
    path: &Path,
    rows: &[Fig5Row],
    panels: &[(String, Vec<f64>)],
    title: &str,
    caption: &str,
) -> Result<()> {
    let (root, all) = figure(path, (1200, 30 + 180 * rows.len() as u32), caption)?;
    let (header, body) = all.split_vertically(30);
    header
        .draw(&Text::new(title.to_string(), (10, 8), ("sans-serif", 15).into_font().color(&BLACK)))
        .map_err(|e| anyhow!("{e}"))?;
    let areas = body.split_evenly((rows.len(), 3));
    // bins of 0.1 up to 2, then one bin for everything ≥ 2
    let edges: Vec<f64> = (0..=20).map(|i| i as f64 * 0.1).collect();
    let counts_of = |costs: &[f64]| {
        let mut counts = vec![0u32; edges.len()];
        for c in costs {
            let b = ((c / 0.1).floor() as usize).min(edges.len() - 1);
            counts[b] += 1;
        }
        counts
    };
    let all_counts: Vec<Vec<u32>> = panels.iter().map(|(_, c)| counts_of(c)).collect();
    // one y scale for every panel, so that rows compare by eye
    let top = all_counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    for (((title, _), counts), area) in panels.iter().zip(&all_counts).zip(areas.iter()) {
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
    finish(&root, path)
}

/// Reads `sessions/demo-pour.csv` (the fixed pouring movement) and resamples it uniformly.
fn pour_demo() -> Result<pourlab::experiments::hoap3::UniformDemo> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sessions/demo-pour.csv");
    let demo = crate::demo::read_demo(&path)
        .or_else(|_| crate::demo::read_demo(Path::new("sessions/demo-pour.csv")))
        .context("reading the pouring demonstration sessions/demo-pour.csv")?;
    let n = demo.t.len();
    let mut dt_s = 0.0;
    let mut columns = Vec::new();
    for (name, c) in demo.names.iter().zip(&demo.columns) {
        let (dt, v) = pourlab::lfd::resample_uniform(&demo.t, c, n)?;
        dt_s = dt;
        columns.push((name.clone(), v));
    }
    Ok(pourlab::experiments::hoap3::UniformDemo { dt_s, columns })
}

/// Grid of the reward contours (per axis).
const CONTOUR_GRID: usize = 41;

/// `hoap3`: Humanoids 2009 goal learning with the two-phase trial (approach to the learned
/// goal, then the demonstrated pour) on the HOAP-3 plane of eq. 13 and the PA-10 y–z plane;
/// reward contours by sampling; second vs third order.
pub fn hoap3(out: &Path, runs: usize, seed: u64) -> Result<String> {
    use pourlab::dmp::Order;
    use pourlab::experiments::hoap3::{self as h, PlaneConfig, PlaneRun};
    let demo = pour_demo()?;
    let orders = [Order::Third, Order::Second];
    let pours: Vec<_> = orders.iter().map(|o| h::pour_movement(&demo, *o)).collect::<Result<_, _>>()?;
    let planes = [PlaneConfig::hoap3(), PlaneConfig::pa10()];
    // jobs: (order, plane, run), collected in job order
    let jobs: Vec<(usize, usize, u64)> =
        (0..2).flat_map(|o| (0..2).flat_map(move |p| (0..runs as u64).map(move |r| (o, p, r)))).collect();
    let pb = progress(jobs.len(), "hoap3");
    let results: Result<Vec<PlaneRun>> = jobs
        .par_iter()
        .map(|&(o, p, r)| {
            let cfg = PlaneConfig { order: orders[o], ..planes[p].clone() };
            let res = h::run_plane(&cfg, &pours[o], seed, r).map_err(|e| anyhow!("run {r}: {e}"));
            pb.inc(1);
            res
        })
        .collect();
    pb.finish_and_clear();
    let results = results?;
    let contours: Vec<h::Contour> = [(0usize, 0usize), (0, 1), (1, 0), (1, 1)]
        .par_iter()
        .map(|&(o, p)| {
            let cfg = PlaneConfig { order: orders[o], ..planes[p].clone() };
            h::contour(&cfg, &pours[o], CONTOUR_GRID, CONTOUR_GRID).map_err(|e| anyhow!("contour: {e}"))
        })
        .collect::<Result<_>>()?;
    let runs_of = |o: usize, p: usize| &results[(o * 2 + p) * runs..(o * 2 + p + 1) * runs];
    // CSVs: the paper's (third-order) runs, the contours, the order comparison
    for (p, name) in [(0, "hoap3"), (1, "hoap3_pa10")] {
        let mut w = csv_writer(&out.join(format!("{name}.csv")))?;
        w.write_record(["run", "trial", "attempt", "reward"])?;
        for (r, res) in runs_of(0, p).iter().enumerate() {
            for (t, attempts) in res.rewards.iter().enumerate() {
                for (a, reward) in attempts.iter().enumerate() {
                    w.write_record([r.to_string(), (t + 1).to_string(), (a + 1).to_string(), format!("{reward:.6}")])?;
                }
            }
        }
        w.flush()?;
        let c = &contours[p];
        let mut w = csv_writer(&out.join(format!("{name}_contour.csv")))?;
        w.write_record(["x_or_y", "y_or_z", "reward"])?;
        for (j, y) in c.ys.iter().enumerate() {
            for (i, x) in c.xs.iter().enumerate() {
                w.write_record([
                    format!("{x:.4}"),
                    format!("{y:.4}"),
                    format!("{:.6}", c.rewards[j * c.xs.len() + i]),
                ])?;
            }
        }
        w.flush()?;
    }
    let mut w = csv_writer(&out.join("hoap3_order.csv"))?;
    w.write_record(["order", "plane", "run", "trial", "attempt", "reward"])?;
    for (o, order) in ["3", "2"].iter().enumerate() {
        for (p, plane) in ["hoap3", "pa10"].iter().enumerate() {
            for (r, res) in runs_of(o, p).iter().enumerate() {
                for (t, attempts) in res.rewards.iter().enumerate() {
                    for (a, reward) in attempts.iter().enumerate() {
                        w.write_record([
                            order.to_string(),
                            plane.to_string(),
                            r.to_string(),
                            (t + 1).to_string(),
                            (a + 1).to_string(),
                            format!("{reward:.6}"),
                        ])?;
                    }
                }
            }
        }
    }
    w.flush()?;
    // mean reward per path, and as a fraction of the best sampled reward
    let per_path = |rs: &[PlaneRun]| -> Vec<(f64, f64)> {
        let paths = rs.first().map(|r| r.rewards.len()).unwrap_or(0);
        (0..paths)
            .map(|t| {
                let v: Vec<f64> = rs.iter().flat_map(|r| r.rewards[t].iter().copied()).collect();
                ((t + 1) as f64, v.iter().sum::<f64>() / v.len().max(1) as f64)
            })
            .collect()
    };
    let mean_of = |curve: &[(f64, f64)], from: usize, to: usize| -> f64 {
        let v: Vec<f64> = curve.iter().filter(|(t, _)| *t >= from as f64 && *t <= to as f64).map(|(_, m)| *m).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let curves: Vec<Vec<(f64, f64)>> = (0..4).map(|k| per_path(runs_of(k / 2, k % 2))).collect();
    let best: Vec<f64> = contours.iter().map(|c| c.best().0).collect();
    let fractions: Vec<Vec<(f64, f64)>> = curves
        .iter()
        .zip(&best)
        .map(|(c, b)| c.iter().map(|(t, m)| (*t, if *b > 0.0 { m / b } else { f64::NAN })).collect())
        .collect();
    let seqs: Vec<Vec<(f64, f64)>> = runs_of(0, 0)
        .iter()
        .take(4)
        .map(|r| r.rewards.iter().flatten().enumerate().map(|(i, v)| ((i + 1) as f64, *v)).collect())
        .collect();
    let series: Vec<Series<'_>> = seqs
        .iter()
        .enumerate()
        .map(|(i, s)| Series { label: format!("run {i}"), points: s, color: COLORS[2 + i % 4], mark: Mark::Line })
        .collect();
    let labels = ["HOAP-3 3rd order", "PA-10 3rd order", "HOAP-3 2nd order", "PA-10 2nd order"];
    let mean_series: Vec<Series<'_>> = fractions
        .iter()
        .enumerate()
        .map(|(k, f)| Series {
            label: labels[k].into(),
            points: f,
            // one colour per plane, one line style per order (3rd solid, 2nd dashed)
            color: COLORS[1 + k % 2],
            mark: if k >= 2 { Mark::Dashed } else { Mark::Line },
        })
        .collect();
    let panels = [
        Panel {
            title: "HOAP-3 plane: reward of successive attempts (runs 0–3)".into(),
            x_label: "attempt".into(),
            y_label: "poured into glass (fraction)".into(),
            series,
        },
        Panel {
            title: format!("Mean reward per exploratory path over {runs} runs, / best sampled reward"),
            x_label: "path (8 attempts)".into(),
            y_label: "mean reward / best sampled".into(),
            series: mean_series,
        },
    ];
    panels_png(&out.join("hoap3.png"), &panels, 1, (1000, 800), &experiment_caption("hoap3", runs, Some(seed)))?;
    let names = [("HOAP-3 plane (eq. 13)", "x [m]", "y [m]"), ("PA-10 at fixed x", "y [m]", "z [m]")];
    let fields: Vec<FieldPanel<'_>> = (0..2)
        .map(|p| FieldPanel {
            title: format!(
                "{}: reward sampled on a grid with its contours, goals tried in run 0, final grad V",
                names[p].0
            ),
            x_label: names[p].1,
            y_label: names[p].2,
            contour: &contours[p],
            vfa: runs_of(0, p).first().map(|r| &r.vfa),
        })
        .collect();
    contour_field_png(&out.join("hoap3_field.png"), &fields, &experiment_caption("hoap3", runs, Some(seed)))?;
    let mut text = String::new();
    for (k, label) in labels.iter().enumerate() {
        let c = &curves[k];
        let means: Vec<String> = c.iter().map(|(_, m)| format!("{m:.3}")).collect();
        writeln!(text, "{label}: mean reward per path {}", means.join(" "))?;
    }
    for (p, name) in ["HOAP-3", "PA-10"].iter().enumerate() {
        let (b, at) = contours[p].best();
        writeln!(text, "{name}: best sampled reward {b:.3} at ({:.3}, {:.3}) m (3rd order)", at[0], at[1])?;
        writeln!(text, "{name}: best sampled reward {:.3} (2nd order)", contours[2 + p].best().0)?;
    }
    for (o, order) in ["3rd", "2nd"].iter().enumerate() {
        let (h3, pa) = (mean_of(&fractions[o * 2], 3, 10), mean_of(&fractions[o * 2 + 1], 8, 10));
        let jump = runs_of(o, 0)
            .iter()
            .chain(runs_of(o, 1))
            .map(|r| r.acceleration_jump)
            .fold(pourlab::experiments::hoap3::JoinJump::default(), |a, b| a.max(b));
        writeln!(
            text,
            "{order} order: mean reward of paths 3–10 (HOAP-3) = {h3:.3} of the best sampled; of paths 8–10 (PA-10) = {pa:.3}; largest acceleration jump at the join {:.3e} m/s² (wrist), {:.3e} rad/s² (tilt)",
            jump.wrist_m_s2, jump.tilt_rad_s2
        )?;
    }
    writeln!(text, "wrote {0}/hoap3_contour.csv, {0}/hoap3_pa10_contour.csv and {0}/hoap3_order.csv", out.display())?;
    Ok(text)
}

/// One panel of `hoap3_field.png`.
struct FieldPanel<'a> {
    title: String,
    x_label: &'static str,
    y_label: &'static str,
    contour: &'a pourlab::experiments::hoap3::Contour,
    vfa: Option<&'a pourlab::learn::vfa::Vfa>,
}

/// Reward levels of the contour lines and their grey.
const CONTOUR_LEVELS: [(f64, u8); 3] = [(0.25, 150), (0.5, 100), (0.75, 50)];

/// The reward sampled on a grid (filled cells, colour bar, contour lines) under the exploratory paths,
/// the start goal and the best sampled point, and the final value-function gradient
/// (arrows with heads), as Humanoids Fig. 5A / 6A / 7.
fn contour_field_png(path: &Path, panels: &[FieldPanel<'_>], caption: &str) -> Result<()> {
    let (root, body) = figure(path, (1500, 720), caption)?;
    let (main, side) = body.split_horizontally(1330);
    let (bar, legend) = side.split_vertically(560);
    let areas = main.split_evenly((1, panels.len().max(1)));
    // from a light grey (reward 0, distinct from the white background) to blue (1)
    let colour = |u: f64| {
        let u = u.clamp(0.0, 1.0);
        let lerp = |a: f64, b: f64| (a + (b - a) * u).round() as u8;
        RGBColor(lerp(228.0, 20.0), lerp(232.0, 155.0), lerp(238.0, 225.0))
    };
    for (area, p) in areas.iter().zip(panels) {
        let c = p.contour;
        let (nx, ny) = (c.xs.len(), c.ys.len());
        if nx < 2 || ny < 2 {
            continue;
        }
        let (x0, x1, y0, y1) = (c.xs[0], c.xs[nx - 1], c.ys[0], c.ys[ny - 1]);
        let (dx, dy) = ((x1 - x0) / (nx - 1) as f64, (y1 - y0) / (ny - 1) as f64);
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(x0 - dx / 2.0..x1 + dx / 2.0, y0 - dy / 2.0..y1 + dy / 2.0)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(p.x_label)
            .y_desc(p.y_label)
            .x_label_formatter(&crate::plot::tick)
            .y_label_formatter(&crate::plot::tick)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(c.rewards.iter().enumerate().map(|(k, r)| {
                let (x, y) = (c.xs[k % nx], c.ys[k / nx]);
                Rectangle::new([(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)], colour(*r).filled())
            }))
            .map_err(|e| anyhow!("{e}"))?;
        // reward contours at 0.25, 0.5 and 0.75 (thin, darker for higher rewards)
        for (level, grey) in CONTOUR_LEVELS {
            let style = RGBColor(grey, grey, grey).stroke_width(1);
            chart
                .draw_series(
                    c.iso_line(level)
                        .into_iter()
                        .map(|[a, b]| PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], style)),
                )
                .map_err(|e| anyhow!("{e}"))?;
        }
        let Some(vfa) = p.vfa else { continue };
        let field = pourlab::session::view::FieldView::of(vfa, 20, None);
        // where V is 0 the learner has not been (σ_V is 2 cm): a faint cross, no arrow
        let v_max = field.arrows.iter().map(|(o, _)| vfa.value(&o[..]).abs()).fold(0.0, f64::max);
        // (below 10⁻³ of the largest |V|: more than 3.7 σ_V from every goal tried); an
        // arrow shorter than 30 % of the longest is drawn at that length, so every
        // direction can be read (the length is |∇V| only above it)
        let mut unexplored = Vec::new();
        let longest = field
            .arrows
            .iter()
            .map(|(o, t)| ((t[0] - o[0]).powi(2) + (t[1] - o[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        for (o, t) in &field.arrows {
            let (ux, uy) = (t[0] - o[0], t[1] - o[1]);
            let len = (ux * ux + uy * uy).sqrt();
            if vfa.value(&o[..]).abs() <= 1e-3 * v_max || len < 1e-12 {
                unexplored.push((o[0], o[1]));
                continue;
            }
            let stretch = (0.3 * longest / len).max(1.0);
            let (ux, uy) = (ux * stretch, uy * stretch);
            let t = [o[0] + ux, o[1] + uy];
            // head: two strokes of 35 % of the shaft, ±25° from it
            let (hx, hy) = (-ux * 0.35, -uy * 0.35);
            let rot = |a: f64| (t[0] + hx * a.cos() - hy * a.sin(), t[1] + hx * a.sin() + hy * a.cos());
            let style = BLACK.stroke_width(1);
            chart
                .draw_series([
                    PathElement::new(vec![(o[0], o[1]), (t[0], t[1])], style),
                    PathElement::new(vec![rot(0.44), (t[0], t[1]), rot(-0.44)], style),
                ])
                .map_err(|e| anyhow!("{e}"))?;
        }
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(unexplored.iter().map(|p| Cross::new(*p, 3, grey.stroke_width(1))))
            .map_err(|e| anyhow!("{e}"))?;
        // one run's path, thin and translucent, so the reward cells under it stay readable
        let goals: Vec<(f64, f64)> = vfa.path().iter().map(|g| (g[0], g.get(1).copied().unwrap_or(0.0))).collect();
        let path = COLORS[1].mix(0.45);
        chart
            .draw_series(goals.windows(2).map(|w| PathElement::new(vec![w[0], w[1]], path.stroke_width(1))))
            .map_err(|e| anyhow!("{e}"))?;
        chart.draw_series(goals.iter().map(|g| Circle::new(*g, 2, path.filled()))).map_err(|e| anyhow!("{e}"))?;
        // where learning started, and the best reward the grid found
        if let Some(start) = goals.first() {
            chart.draw_series([Circle::new(*start, 6, BLACK.stroke_width(2))]).map_err(|e| anyhow!("{e}"))?;
        }
        let (_, best) = c.best();
        chart.draw_series([TriangleMarker::new((best[0], best[1]), 7, BLACK.filled())]).map_err(|e| anyhow!("{e}"))?;
    }
    draw_legend(
        &legend,
        &[
            LegendEntry { label: "reward 0.25 / 0.5 / 0.75", color: RGBColor(90, 90, 90), mark: Mark::Line },
            LegendEntry { label: "goals tried (run 0)", color: COLORS[1], mark: Mark::Line },
            LegendEntry { label: "grad V (final)", color: BLACK, mark: Mark::Line },
            LegendEntry { label: "V ≈ 0: not explored", color: RGBColor(150, 150, 150), mark: Mark::Dots },
            LegendEntry { label: "start goal (ring)", color: BLACK, mark: Mark::Dots },
            LegendEntry { label: "best sampled (triangle)", color: BLACK, mark: Mark::Dots },
        ],
        0,
    )?;
    // colour bar: reward 0 … 1 (fraction of the fill in the glass)
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(46)
        .margin_right(8)
        .y_label_area_size(44)
        .caption("reward", ("sans-serif", 14))
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(|e| anyhow!("{e}"))?;
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .y_labels(6)
        .y_label_formatter(&crate::plot::tick)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    cb.draw_series((0..50).map(|i| {
        let v = i as f64 / 50.0;
        Rectangle::new([(0.0, v), (1.0, v + 0.02)], colour(v + 0.01).filled())
    }))
    .map_err(|e| anyhow!("{e}"))?;
    finish(&root, path)
}

/// `findings`: every finding of RAS §3–4 (see [`pourlab::experiments::findings`]) under
/// each of the 16 combinations of the open readings; `findings.csv` (one line per finding
/// and combination) and `findings.md` (the README's table), which is also returned.
pub fn findings(out: &Path, runs: usize, seed: u64) -> Result<String> {
    use pourlab::experiments::findings::{self as fd, Readings};
    let readings = Readings::all();
    let setups = fd::setups();
    let jobs: Vec<(ScheduleConfig, u64)> = readings
        .iter()
        .flat_map(|r| setups.iter().map(move |(_, c)| r.apply(c)))
        .flat_map(|c| (0..runs as u64).map(move |i| (c.clone(), i)))
        .collect();
    let results = run_jobs(&jobs, seed, "findings")?;
    let mut per_reading = Vec::new();
    let mut chunks = results.chunks(runs.max(1));
    for r in &readings {
        let tests: Vec<(String, Vec<Vec<Option<f64>>>)> = setups
            .iter()
            .map(|(name, _)| {
                (name.clone(), chunks.next().unwrap_or(&[]).iter().map(|x| x.epoch_tests.clone()).collect())
            })
            .collect();
        per_reading.push((*r, fd::evaluate(&tests)));
    }
    let mut w = csv_writer(&out.join("findings.csv"))?;
    w.write_record(["finding", "claim", "quote", "readings", "criterion", "numbers", "verdict"])?;
    for (r, fs) in &per_reading {
        for f in fs {
            w.write_record([f.id, f.claim, f.quote, &r.label(), f.criterion, &f.numbers, f.verdict.word()])?;
        }
    }
    w.flush()?;
    let md = fd::markdown(&per_reading, runs, seed);
    std::fs::write(out.join("findings.md"), &md)
        .with_context(|| format!("writing {}", out.join("findings.md").display()))?;
    Ok(md)
}

/// The test cost `compare` measures sample efficiency against.
const REACH_COST: f64 = 0.1;

/// `compare`: every shape learner on the combined task with the same seeds — the papers'
/// and the sample-efficient ones with their ablations ([`learning::efficient_methods`]);
/// per method the final test cost and the trials to a test cost ≤ 0.1 (median over runs,
/// runs that never get there counted as never; and how many runs reach it), also in
/// `compare_summary.csv`; `compare.png` draws the median test cost against the trials used.
pub fn compare(out: &Path, runs: usize, seed: u64) -> Result<String> {
    let methods = learning::efficient_methods();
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
        // per epoch: the trials each run had used up to its test (epochs that sequential
        // selection ended early make them differ between runs), and the test costs
        let mut by_epoch: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for (ri, res) in rs.iter().enumerate() {
            for (e, (trial, cost)) in summary::test_trials(res).into_iter().enumerate() {
                w.write_record([name.to_string(), ri.to_string(), trial.to_string(), fmt(cost)])?;
                if by_epoch.len() <= e {
                    by_epoch.push((Vec::new(), Vec::new()));
                }
                by_epoch[e].0.push(trial as f64);
                if let Some(c) = cost {
                    by_epoch[e].1.push(c);
                }
            }
        }
        // the curve at the median trials used up to each epoch's test
        let curve: Vec<(f64, f64)> =
            by_epoch.iter().map(|(t, c)| (summary::quartiles(t).1, summary::quartiles(c).1)).collect();
        let used: Vec<usize> = rs.iter().map(|r| r.trials.len()).collect();
        let (fewest, most) = (used.iter().min().copied().unwrap_or(0), used.iter().max().copied().unwrap_or(0));
        let used_text = if fewest == most { format!("{most}") } else { format!("{fewest}–{most}") };
        let last_costs = by_epoch.last().map(|(_, c)| summary::quartiles(c)).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        let (reach_median, reached) = summary::reach_over_runs(rs, REACH_COST);
        let reach_text = match reach_median {
            // a median of whole trials is whole or half (24.5 is not 24): never rounded
            Some(m) => format!("{m}"),
            None => "never (median)".into(),
        };
        writeln!(
            text,
            "{name}: median test cost {:.3} [{:.3}, {:.3}] after {used_text} trials; trials to test cost ≤ {REACH_COST}: {reach_text} ({reached} of {} runs reach it)",
            last_costs.1,
            last_costs.0,
            last_costs.2,
            rs.len()
        )?;
        sw.write_record([
            name.to_string(),
            rs.len().to_string(),
            // the most trials a run used (fewer when sequential selection ended epochs early)
            most.to_string(),
            format!("{:.6}", last_costs.1),
            format!("{:.6}", last_costs.0),
            format!("{:.6}", last_costs.2),
            reach_median.map_or_else(|| "never".into(), |m| format!("{m:.1}")),
            reached.to_string(),
        ])?;
        curves.push((name.to_string(), curve));
    }
    w.flush()?;
    sw.flush()?;
    // left: the four learners beside the efficient one; right: what makes the difference
    let style = |name: &str| -> (RGBColor, Mark) {
        match name {
            "pi2" => (COLORS[1], Mark::Line),
            "nac" => (COLORS[2], Mark::Line),
            "power" => (COLORS[3], Mark::Line),
            "pibb" => (COLORS[4], Mark::Line),
            learning::EFFICIENT => (COLORS[5], Mark::Line),
            "pi2-cma, no mirroring" => (COLORS[5], Mark::Dashed),
            "pi2-cma, no sequential selection" => (COLORS[1], Mark::Dots),
            "pi2-cma, no adaptation" => (COLORS[2], Mark::Dashed),
            "pi2-cma, no reuse" => (COLORS[3], Mark::Dashed),
            "pi2-cma, no restart" => (COLORS[4], Mark::Dashed),
            "pi2-cma, the papers' goal learning" => (COLORS[0], Mark::Dashed),
            "pi2 with pi2-cma's goal learning and restart" => (COLORS[1], Mark::Dashed),
            "pibb-cma" => (COLORS[0], Mark::Line),
            _ => (COLORS[5], Mark::Dots),
        }
    };
    let series_of = |names: &[&str]| -> Vec<Series<'_>> {
        curves
            .iter()
            .filter(|(n, _)| names.contains(&n.as_str()))
            .map(|(n, c)| {
                let (color, mark) = style(n);
                Series { label: n.clone(), points: c, color, mark }
            })
            .collect()
    };
    let left = ["pi2", "nac", "power", "pibb", learning::EFFICIENT];
    let right: Vec<&str> = curves
        .iter()
        .map(|(n, _)| n.as_str())
        .filter(|n| *n == "pi2" || *n == learning::EFFICIENT || !left.contains(n))
        .collect();
    panels_png(
        &out.join("compare.png"),
        &[
            Panel {
                title: format!("Median test cost over {runs} runs (combined goal + shape)"),
                x_label: "trials used".into(),
                y_label: "cost (eq. 13)".into(),
                series: series_of(&left),
            },
            Panel {
                title: format!("{}: what makes the difference", learning::EFFICIENT),
                x_label: "trials used".into(),
                y_label: "cost (eq. 13)".into(),
                series: series_of(&right),
            },
        ],
        2,
        (1600, 550),
        &experiment_caption("compare", runs, Some(seed)),
    )?;
    Ok(text)
}

/// `fig6` / `fig7` / `fig8` / `fig7-efficient` / `fig7-efficient-gp`: the robot experiments through the session
/// state machine. The text gives run 0's test costs per panel and, with more than one run,
/// the median over runs of each epoch's test and the mean of its absolute value (how far
/// the runs are from a pour that neither spills nor leaves liquid; rejected readings left
/// out), and the median and mean of the tests' true cost: the grams that truly did not
/// reach the glass (spilled or left in the bottle) before the scale's ±10 g noise and false
/// zeros, which only the simulator knows and no learner sees (rejected readings included:
/// the pour happened whatever the scale reported). With fig7-efficient(-gp), also the verdict on
/// the robot goal ([`pourlab::experiments::robot::RobotGoal`], with `--runs` above 1). The CSV has
/// both for every trial (`cost_g` empty where the reading was rejected, `true_cost_g`
/// empty where no reading was taken).
pub fn robot_figure(out: &Path, name: &str, runs: usize, seed: u64) -> Result<String> {
    use pourlab::experiments::robot::{self, RobotPanel};
    let panels: Vec<RobotPanel> = match name {
        "fig6" => robot::fig6(),
        "fig7" => robot::fig7(),
        "fig7-efficient" => robot::fig7_efficient(),
        "fig7-efficient-gp" => robot::fig7_efficient_goal_by_gp(),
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
    w.write_record(["panel", "run", "trial", "epoch", "kind", "cost_g", "rejected", "true_cost_g"])?;
    let mut text = String::new();
    let mut curves: Vec<(String, Points, Points, usize, Points)> = Vec::new();
    let mut panel_tests: Vec<Vec<Vec<f64>>> = vec![Vec::new(); panels.len()];
    // per panel and epoch: the true cost of each run's test, rejected readings included
    let mut panel_true_tests: Vec<Vec<Vec<f64>>> = vec![Vec::new(); panels.len()];
    // per panel and epoch: the trials each run had used up to that test
    let mut panel_test_trials: Vec<Vec<Vec<f64>>> = vec![Vec::new(); panels.len()];
    for (i, res) in results.iter().enumerate() {
        let (p, r) = jobs[i];
        let panel = &panels[p];
        let mut epoch_offset = 0;
        let mut stage_start = 0;
        let mut all = Vec::new();
        let mut tests = Vec::new();
        let mut true_tests = Vec::new();
        for len in &res.stage_lengths {
            let stage_trials = &res.trials[stage_start..stage_start + len];
            for (k, t) in stage_trials.iter().enumerate() {
                let n = stage_start + k + 1;
                let kind = if t.stage.map(|s| s.kind()) == Some("test") { "test" } else { "explore" };
                let cost = if robot::is_gap(t) { None } else { t.cost_g };
                let true_cost = res.true_cost_g.get(stage_start + k).copied().flatten();
                w.write_record([
                    panel.panel.to_string(),
                    r.to_string(),
                    n.to_string(),
                    (epoch_offset + t.epoch + 1).to_string(),
                    kind.to_string(),
                    fmt(cost),
                    robot::is_gap(t).to_string(),
                    fmt(true_cost),
                ])?;
                all.push((n as f64, cost.unwrap_or(f64::NAN)));
                if kind == "test" {
                    tests.push((n as f64, cost.unwrap_or(f64::NAN)));
                    true_tests.push(true_cost.unwrap_or(f64::NAN));
                }
            }
            epoch_offset += stage_trials.iter().map(|t| t.epoch + 1).max().unwrap_or(0);
            stage_start += len;
        }
        for (e, ((n, c), truth)) in tests.iter().zip(&true_tests).enumerate() {
            if panel_tests[p].len() <= e {
                panel_tests[p].push(Vec::new());
                panel_true_tests[p].push(Vec::new());
                panel_test_trials[p].push(Vec::new());
            }
            panel_test_trials[p][e].push(*n);
            if c.is_finite() {
                panel_tests[p][e].push(*c);
            }
            if truth.is_finite() {
                panel_true_tests[p][e].push(*truth);
            }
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
            // a chained panel's later stages start after a change (fig8 A: the new bottle):
            // a dashed vertical line between the last trial before and the first after
            let (lo, hi) = all
                .iter()
                .map(|p| p.1)
                .filter(|c| c.is_finite())
                .fold((0.0f64, 0.0f64), |(a, b), c| (a.min(c), b.max(c)));
            let mut changes = Vec::new();
            let mut at = 0;
            for len in res.stage_lengths.iter().take(res.stage_lengths.len().saturating_sub(1)) {
                at += len;
                let x = at as f64 + 0.5;
                changes.extend([(x, lo), (x, hi), (x, f64::NAN)]);
            }
            curves.push((format!("{}: {}", panel.panel, panel.label), all, tests, gaps, changes));
        }
    }
    w.flush()?;
    if runs > 1 {
        let per_epoch = |tests: &[Vec<f64>], digits: usize| -> String {
            let medians: Vec<String> = tests
                .iter()
                .map(|c| {
                    let mean_abs = c.iter().map(|v| v.abs()).sum::<f64>() / c.len().max(1) as f64;
                    format!("{:.digits$} ({mean_abs:.digits$})", summary::quartiles(c).1)
                })
                .collect();
            medians.join(" ")
        };
        for ((panel, tests), truth) in panels.iter().zip(&panel_tests).zip(&panel_true_tests) {
            writeln!(
                text,
                "{name} {}: over {runs} runs, the test cost per epoch (g), median (mean of |cost|): {}",
                panel.panel,
                per_epoch(tests, 0)
            )?;
            writeln!(
                text,
                "{name} {}: the tests' true cost (g not in the glass, before the scale's noise; rejected readings included), median (mean): {}",
                panel.panel,
                per_epoch(truth, 1)
            )?;
        }
        if name.starts_with("fig7-efficient") {
            let of_panel = |p: usize| -> Vec<robot::PanelRun> {
                jobs.iter().zip(&results).filter(|((q, _), _)| *q == p).map(|(_, r)| r.clone()).collect()
            };
            writeln!(text, "{name}: {}", robot::RobotGoal::measure(&of_panel(0), &of_panel(1)).sentence())?;
        }
    }
    // with more than one run, each panel also draws the median test over runs, at the
    // median trials used up to it (sequential selection can end a run's epochs early)
    let median_tests: Vec<Points> = panel_tests
        .iter()
        .zip(&panel_test_trials)
        .map(|(per_epoch, trials)| {
            if runs < 2 {
                return Vec::new();
            }
            trials.iter().zip(per_epoch).map(|(t, c)| (summary::quartiles(t).1, summary::quartiles(c).1)).collect()
        })
        .collect();
    let of_run = if runs > 1 { " of run 0" } else { "" };
    let panels_fig: Vec<Panel<'_>> = curves
        .iter()
        .zip(&median_tests)
        .map(|((title, all, tests, gaps, changes), medians)| {
            let mut series = vec![
                Series {
                    label: format!("all trials{of_run} ({gaps} gaps: rejected readings)"),
                    points: all,
                    color: COLORS[0],
                    mark: Mark::Line,
                },
                Series { label: format!("noise-free test{of_run}"), points: tests, color: COLORS[1], mark: Mark::Dots },
            ];
            if !medians.is_empty() {
                series.push(Series {
                    label: format!("median test over {runs} runs"),
                    points: medians,
                    color: COLORS[2],
                    mark: Mark::Line,
                });
            }
            if !changes.is_empty() {
                let first = changes[0].0 + 0.5;
                series.push(Series {
                    label: format!("set-up changed (from trial {first:.0})"),
                    points: changes,
                    color: COLORS[2],
                    mark: Mark::Dashed,
                });
            }
            Panel { title: title.clone(), x_label: "trial".into(), y_label: "spilled [g] (eq. 14)".into(), series }
        })
        .collect();
    let cols = if panels_fig.len() > 1 { 2 } else { 1 };
    let rows = panels_fig.len().div_ceil(cols) as u32;
    panels_png(
        &out.join(format!("{name}.png")),
        &panels_fig,
        cols,
        (800 * cols as u32, 380 * rows),
        &experiment_caption(name, runs, Some(seed)),
    )?;
    Ok(text)
}
