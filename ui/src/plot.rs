//! PNG figures with plotters. Text is drawn with a font compiled into the binary
//! (egui's Ubuntu-Light), so no system font library is needed.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: Once = Once::new();

/// Makes the embedded font available to plotters as "sans-serif".
pub fn init_font() {
    FONT.call_once(|| {
        // A font that does not parse is a build defect, not a user error; plotters then
        // falls back to drawing no text, which is visible in every figure.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// One series of a line panel.
pub struct Series<'a> {
    /// Legend label.
    pub label: String,
    /// Points; a NaN y breaks the line (a gap).
    pub points: &'a [(f64, f64)],
    /// Colour.
    pub color: RGBColor,
    /// Draw dots instead of a line.
    pub dots: bool,
}

/// One panel: title, axis labels, series.
pub struct Panel<'a> {
    /// Title above the panel.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Series drawn in the panel.
    pub series: Vec<Series<'a>>,
}

/// Palette shared by all figures.
pub const COLORS: [RGBColor; 6] = [
    RGBColor(30, 30, 30),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

fn bounds(series: &[Series<'_>]) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    if !xr.0.is_finite() {
        xr = (0.0, 1.0);
        yr = (0.0, 1.0);
    }
    let pad = |r: (f64, f64), top: f64| {
        let w = (r.1 - r.0).abs().max(1e-9);
        (r.0 - 0.05 * w, r.1 + top * w)
    };
    // headroom above the data for the legend (upper right), so it covers no point
    (pad(xr, 0.05), pad(yr, 0.3))
}

/// A tick label: whole numbers without a decimal point (trial 5, not 5.0), others with
/// the digits they need (at most 3 decimals).
pub fn tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        format!("{:.0}", v.round())
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Fails with a plain message naming `path` when the PNG cannot be created there (a
/// missing folder, no permission), before anything is drawn: the plotting library's own
/// error would only surface at the end, as a debug dump.
pub fn ensure_writable(path: &Path) -> Result<()> {
    std::fs::File::create(path).map(drop).with_context(|| format!("creating the image {}", path.display()))
}

/// Draws `panels` stacked in a grid of `cols` columns into a PNG of `width × height`.
pub fn panels_png(path: &Path, panels: &[Panel<'_>], cols: usize, width: u32, height: u32) -> Result<()> {
    init_font();
    ensure_writable(path)?;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let rows = panels.len().div_ceil(cols.max(1));
    let areas = root.split_evenly((rows, cols.max(1)));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let ((x0, x1), (y0, y1)) = bounds(&panel.series);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for s in &panel.series {
            let color = s.color;
            if s.dots {
                chart
                    .draw_series(
                        s.points.iter().filter(|p| p.1.is_finite()).map(|&p| Circle::new(p, 3, color.filled())),
                    )
                    .map_err(|e| anyhow!("{e}"))?
                    .label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
            } else {
                // split at NaN so that missing values show as gaps; one element per segment,
                // because plotters' mitred joins spike where a thick polyline turns back
                let segments = s
                    .points
                    .split(|p| !p.1.is_finite())
                    .flat_map(|run| run.windows(2))
                    .map(|w| PathElement::new(vec![w[0], w[1]], color.stroke_width(2)));
                chart
                    .draw_series(segments)
                    .map_err(|e| anyhow!("{e}"))?
                    .label(s.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                // a value between two gaps has no neighbour to draw a line to: a dot
                let lone = s.points.split(|p| !p.1.is_finite()).filter(|run| run.len() == 1).map(|run| run[0]);
                chart.draw_series(lone.map(|p| Circle::new(p, 3, color.filled()))).map_err(|e| anyhow!("{e}"))?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn ticks_show_whole_numbers_without_a_decimal_point() {
        assert_eq!(super::tick(&5.0), "5");
        assert_eq!(super::tick(&2.5), "2.5");
        assert_eq!(super::tick(&0.125), "0.125");
        assert_eq!(super::tick(&-1.0), "-1");
    }
}
