//! `pourlab experiment fig2`: sequencing of second- vs third-order DMPs.

use std::path::Path;

use anyhow::{Context, Result};
use pourlab::dmp::Order;
use pourlab::experiments::fig2;

use crate::plot::{COLORS, Mark, Panel, Series, experiment_caption, panels_png};

/// The acceleration jump at the join, per order, as printed by the command.
pub struct Fig2Summary {
    /// `(order, |a(join) − a(join − 1)|)` for order 2, then 3 (1/s²; the jump includes one
    /// step of ordinary change).
    pub jumps: Vec<(u8, f64)>,
}

fn order_number(o: Order) -> u8 {
    match o {
        Order::Second => 2,
        Order::Third => 3,
    }
}

/// Runs the experiment and writes `fig2.csv` and `fig2.png` into `out`.
pub fn run(out: &Path) -> Result<Fig2Summary> {
    let runs = fig2::run(&fig2::Fig2Config::default()).context("running the sequencing experiment")?;
    let csv_path = out.join("fig2.csv");
    let mut w = csv::Writer::from_path(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
    w.write_record(["t", "order", "position", "velocity", "acceleration"])?;
    for r in &runs {
        let tr = &r.sequenced.track;
        for i in 0..tr.len() {
            w.write_record([
                format!("{:.4}", r.time_s[i]),
                order_number(r.order).to_string(),
                format!("{:.9}", tr.position[i]),
                format!("{:.9}", tr.velocity[i]),
                format!("{:.9}", tr.acceleration[i]),
            ])?;
        }
    }
    w.flush()?;

    let series_of = |f: &dyn Fn(&pourlab::dmp::Track, usize) -> f64| -> Vec<Vec<(f64, f64)>> {
        runs.iter()
            .map(|r| (0..r.sequenced.track.len()).map(|i| (r.time_s[i], f(&r.sequenced.track, i))).collect())
            .collect()
    };
    let pos = series_of(&|t, i| t.position[i]);
    let vel = series_of(&|t, i| t.velocity[i]);
    let acc = series_of(&|t, i| t.acceleration[i]);
    fn panel<'a>(runs: &[fig2::Fig2Run], title: &str, ylabel: &str, data: &'a [Vec<(f64, f64)>]) -> Panel<'a> {
        Panel {
            title: title.to_string(),
            x_label: "t [s]".into(),
            y_label: ylabel.into(),
            series: data
                .iter()
                .zip(runs)
                .enumerate()
                .map(|(k, (pts, r))| Series {
                    label: format!("{} order", if order_number(r.order) == 2 { "2nd" } else { "3rd" }),
                    points: pts,
                    color: COLORS[k + 1],
                    mark: if order_number(r.order) == 2 { Mark::Dashed } else { Mark::Line },
                })
                .collect(),
        }
    }
    let panels = [
        panel(&runs, "Position (two sequenced primitives)", "position (unitless)", &pos),
        panel(&runs, "Velocity", "velocity [1/s]", &vel),
        panel(&runs, "Acceleration", "acceleration [1/s²]", &acc),
    ];
    panels_png(&out.join("fig2.png"), &panels, 1, (900, 1000), &experiment_caption("fig2", 0, None))?;
    Ok(Fig2Summary { jumps: runs.iter().map(|r| (order_number(r.order), r.sequenced.acceleration_jump())).collect() })
}
