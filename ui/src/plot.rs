//! PNG figures with plotters. Text is drawn with a font compiled into the binary
//! (egui's Ubuntu-Light), so no system font library is needed.
//!
//! Every PNG the binary writes has the same look: axis labels with units, whole-number
//! ticks without a decimal point, the legend in its own column beside the data (never
//! over it), one colour per quantity and one line style per variant (solid / dashed),
//! lone points between gaps drawn as dots, and a caption line under the figure naming
//! the command, seed and runs that made it ([`figure`], [`experiment_caption`]).

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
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

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid line (a lone point between gaps as a dot).
    Line,
    /// A dashed line: the other variant of a quantity drawn solid (before / after,
    /// second / third order).
    Dashed,
    /// A dot of radius 3 px per finite point and no line; NaN points are left out.
    Dots,
}

/// One series of a line panel.
pub struct Series<'a> {
    /// The series' text in the legend column, whose width follows the longest label.
    pub label: String,
    /// Points; a NaN y breaks the line (a gap).
    pub points: &'a [(f64, f64)],
    /// Colour of the line or dots and of the legend mark, usually one of [`COLORS`].
    pub color: RGBColor,
    /// Line, dashed line or dots.
    pub mark: Mark,
}

/// One panel: title, axis labels, series.
pub struct Panel<'a> {
    /// Title above the panel.
    pub title: String,
    /// Text under the x axis, with its unit, e.g. `"t [s]"`.
    pub x_label: String,
    /// Text beside the y axis, with its unit, e.g. `"velocity [1/s]"`.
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
    let pad = |r: (f64, f64)| {
        let w = (r.1 - r.0).abs().max(1e-9);
        (r.0 - 0.05 * w, r.1 + 0.05 * w)
    };
    (pad(xr), pad(yr))
}

/// A tick label: whole numbers without a decimal point (trial 5, not 5.0), others with
/// the digits they need (at most 3 decimals).
pub fn tick(v: &f64) -> String {
    let s = if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        format!("{:.0}", v.round())
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    // a tick at (or rounding to) zero reads "0", never "-0"
    if s == "-0" { "0".into() } else { s }
}

/// The caption line of an experiment's figure: the command that makes it again (`seed`
/// `None` for a deterministic experiment, which has neither runs nor a seed).
pub fn experiment_caption(name: &str, runs: usize, seed: Option<u64>) -> String {
    let args = match seed {
        Some(seed) => format!(" --runs {runs} --seed {seed}"),
        None => " (deterministic: no runs, no seed)".into(),
    };
    format!("pourlab experiment {name}{args}   ·   pourlab {}", env!("CARGO_PKG_VERSION"))
}

/// Height of the caption strip under every figure (px).
const CAPTION_PX: u32 = 26;

/// A drawing area of a figure being drawn.
pub type Area<'a> = DrawingArea<Png<'a>, Shift>;

pub use png::Png;

/// The PNG backend, in its own module: plotters' backend traits are in scope only here.
mod png {
    use plotters::prelude::*;
    use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, text_anchor};

    /// The PNG backend: plotters' `BitMapBackend` for everything but text, which it draws
    /// with each glyph at its own left side bearing. (plotters 0.3.7's ab_glyph text drops the
    /// bearing, `px_bounds().min.x`, so glyphs start at the pen position and the spacing of
    /// every label is uneven: "att empts"; and it truncates the glyph's top towards zero,
    /// which lifts some glyphs by a pixel: "poᵘring".) The baseline is half the font size
    /// below the anchor, as in plotters.
    pub struct Png<'a>(pub(super) BitMapBackend<'a>);

    impl Png<'_> {
        fn font() -> Option<ab_glyph::FontRef<'static>> {
            ab_glyph::FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).ok()
        }
    }

    impl DrawingBackend for Png<'_> {
        type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

        fn get_size(&self) -> (u32, u32) {
            self.0.get_size()
        }

        fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.ensure_prepared()
        }

        fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.present()
        }

        fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.draw_pixel(p, c)
        }

        fn draw_line<S: BackendStyle>(
            &mut self,
            from: BackendCoord,
            to: BackendCoord,
            style: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.draw_line(from, to, style)
        }

        fn draw_rect<S: BackendStyle>(
            &mut self,
            a: BackendCoord,
            b: BackendCoord,
            style: &S,
            fill: bool,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.draw_rect(a, b, style, fill)
        }

        fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            path: I,
            style: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.draw_path(path, style)
        }

        fn draw_circle<S: BackendStyle>(
            &mut self,
            center: BackendCoord,
            radius: u32,
            style: &S,
            fill: bool,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.draw_circle(center, radius, style, fill)
        }

        fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            vert: I,
            style: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.fill_polygon(vert, style)
        }

        fn blit_bitmap(
            &mut self,
            pos: BackendCoord,
            (w, h): (u32, u32),
            src: &[u8],
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.0.blit_bitmap(pos, (w, h), src)
        }

        fn draw_text<S: BackendTextStyle>(
            &mut self,
            text: &str,
            style: &S,
            pos: BackendCoord,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            use ab_glyph::{Font, ScaleFont};
            let colour = style.color();
            let Some(font) = Self::font() else { return self.0.draw_text(text, style, pos) };
            if colour.alpha == 0.0 {
                return Ok(());
            }
            // the anchor as plotters computes it, from the same layout box
            let ((min_x, min_y), (max_x, max_y)) =
                style.layout_box(text).map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
            let (width, height) = (max_x - min_x, max_y - min_y);
            let dx = match style.anchor().h_pos {
                text_anchor::HPos::Left => 0,
                text_anchor::HPos::Right => -width,
                text_anchor::HPos::Center => -width / 2,
            };
            let dy = match style.anchor().v_pos {
                text_anchor::VPos::Top => 0,
                text_anchor::VPos::Center => -height / 2,
                text_anchor::VPos::Bottom => -height,
            };
            let trans = style.transform();
            let (w, h) = self.get_size();
            let size = style.size() as f32;
            let scaled = font.as_scaled(size);
            let mut pen = 0.0_f32;
            let mut prev = None;
            let mut pixels = Vec::new();
            for c in text.chars() {
                let id = scaled.glyph_id(c);
                if let Some(p) = prev {
                    pen += scaled.kern(p, id);
                }
                prev = Some(id);
                let glyph = id.with_scale_and_position(size, ab_glyph::point(pen, 0.0));
                if let Some(outline) = font.outline_glyph(glyph) {
                    let bounds = outline.px_bounds();
                    // px_bounds are whole pixels; truncating `size / 2 + min.y` towards zero
                    // (as plotters does) lifts glyphs whose box starts one pixel lower
                    let (gx, gy) = (bounds.min.x as i32, (size / 2.0).floor() as i32 + bounds.min.y as i32);
                    outline.draw(|x, y, coverage| pixels.push((gx + x as i32, gy + y as i32, coverage)));
                }
                pen += scaled.h_advance(id);
            }
            for (x, y, coverage) in pixels {
                let (x, y) = trans.transform(x + dx - min_x, y + dy - min_y);
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                    let c = BackendColor { alpha: colour.alpha * f64::from(coverage), rgb: colour.rgb };
                    self.0.draw_pixel((x, y), c)?;
                }
            }
            Ok(())
        }
    }
}

/// Starts a `width × height` PNG at `path` (checked writable first): white, with
/// `caption` in a strip along the bottom. Returns the root (to `present`) and the area
/// above the caption to draw in.
pub fn figure<'a>(path: &'a Path, (width, height): (u32, u32), caption: &str) -> Result<(Area<'a>, Area<'a>)> {
    init_font();
    ensure_writable(path)?;
    let root = Png(BitMapBackend::new(path, (width, height + CAPTION_PX))).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (body, foot) = root.split_vertically(height);
    foot.draw(&Text::new(caption.to_string(), (10, 6), ("sans-serif", 13).into_font().color(&RGBColor(90, 90, 90))))
        .map_err(|e| anyhow!("{e}"))?;
    Ok((root, body))
}

/// Writes the figure out.
pub fn finish(root: &Area<'_>, path: &Path) -> Result<()> {
    root.present().with_context(|| format!("writing {}", path.display()))
}

/// Width of a legend column for these labels (px).
fn legend_width(labels: &[&str]) -> u32 {
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    (44 + 7 * chars).clamp(90, 300)
}

/// One legend entry: its label, colour and mark.
pub struct LegendEntry<'a> {
    /// The text drawn right of the mark, in black 13 px sans-serif.
    pub label: &'a str,
    /// Colour of the mark (line, dashes or dot) before the text.
    pub color: RGBColor,
    /// Mark drawn before the text.
    pub mark: Mark,
}

/// Draws a legend into its own column `area`, top-aligned next to the plot, so it
/// covers no data whatever the data do.
pub fn draw_legend(area: &Area<'_>, entries: &[LegendEntry<'_>], top_px: i32) -> Result<()> {
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    for (i, e) in entries.iter().enumerate() {
        let y = top_px + 18 * i as i32 + 8;
        let style = e.color.stroke_width(2);
        match e.mark {
            Mark::Line => area.draw(&PathElement::new(vec![(6, y), (30, y)], style)),
            Mark::Dashed => area.draw(&DashedPathElement::new(vec![(6, y), (30, y)], 5, 3, style)),
            Mark::Dots => area.draw(&Circle::new((18, y), 3, e.color.filled())),
        }
        .map_err(|e| anyhow!("{e}"))?;
        area.draw(&Text::new(e.label.to_string(), (36, y - 7), font.clone())).map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// Fails with a plain message naming `path` when the PNG cannot be created there (a
/// missing folder, no permission), before anything is drawn: the plotting library's own
/// error would only surface at the end, as a debug dump.
pub fn ensure_writable(path: &Path) -> Result<()> {
    std::fs::File::create(path).map(drop).with_context(|| format!("creating the image {}", path.display()))
}

/// Draws `panels` stacked in a grid of `cols` columns into a PNG of `width × height`
/// (plus the caption strip), each panel with its legend in a column to its right.
pub fn panels_png(
    path: &Path,
    panels: &[Panel<'_>],
    cols: usize,
    (width, height): (u32, u32),
    caption: &str,
) -> Result<()> {
    let (root, body) = figure(path, (width, height), caption)?;
    let rows = panels.len().div_ceil(cols.max(1));
    let areas = body.split_evenly((rows, cols.max(1)));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let labels: Vec<&str> = panel.series.iter().map(|s| s.label.as_str()).collect();
        let (plot_area, legend_area) =
            area.split_horizontally(area.dim_in_pixel().0.saturating_sub(legend_width(&labels)));
        let ((x0, x1), (y0, y1)) = bounds(&panel.series);
        let mut chart = ChartBuilder::on(&plot_area)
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
            let dot = |p: (f64, f64)| Circle::new(p, 3, color.filled());
            if s.mark == Mark::Dots {
                chart
                    .draw_series(s.points.iter().filter(|p| p.1.is_finite()).map(|&p| dot(p)))
                    .map_err(|e| anyhow!("{e}"))?;
                continue;
            }
            // split at NaN so that missing values show as gaps
            let runs = || s.points.split(|p| !p.1.is_finite());
            if s.mark == Mark::Dashed {
                chart
                    .draw_series(
                        runs()
                            .filter(|r| r.len() > 1)
                            .map(|r| DashedPathElement::new(r.to_vec(), 6, 4, color.stroke_width(2))),
                    )
                    .map_err(|e| anyhow!("{e}"))?;
            } else {
                // one element per segment, because plotters' mitred joins spike where a
                // thick polyline turns back
                let segments = runs()
                    .flat_map(|r| r.windows(2))
                    .map(|w| PathElement::new(vec![w[0], w[1]], color.stroke_width(2)));
                chart.draw_series(segments).map_err(|e| anyhow!("{e}"))?;
            }
            // a value between two gaps has no neighbour to draw a line to: a dot
            chart.draw_series(runs().filter(|r| r.len() == 1).map(|r| dot(r[0]))).map_err(|e| anyhow!("{e}"))?;
        }
        let entries: Vec<LegendEntry<'_>> =
            panel.series.iter().map(|s| LegendEntry { label: &s.label, color: s.color, mark: s.mark }).collect();
        draw_legend(&legend_area, &entries, 40)?;
    }
    finish(&root, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Data in the upper-right corner (where a legend inside the plot
    /// sits) stay visible, the legend is drawn in its own column, and the caption line
    /// is under the figure.
    #[test]
    fn the_legend_sits_beside_the_data_and_the_caption_under_the_figure() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        // along the top edge, then down the right edge
        let pts: Vec<(f64, f64)> = (0..=100)
            .map(|i| (i as f64 / 100.0, 1.0))
            .chain((0..=100).map(|i| (1.0, 1.0 - i as f64 / 100.0)))
            .collect();
        let label = "a long legend label for the corner data";
        let panel = Panel {
            title: "corner".into(),
            x_label: "x [m]".into(),
            y_label: "y [m]".into(),
            series: vec![Series { label: label.into(), points: &pts, color: RGBColor(255, 0, 255), mark: Mark::Line }],
        };
        panels_png(&path, &[panel], 1, (600, 400), "the caption line").unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (600, 400 + CAPTION_PX));
        let legend_x = 600 - legend_width(&[label]);
        let magenta: Vec<(u32, u32)> =
            img.enumerate_pixels().filter(|(_, _, p)| p.0 == [255, 0, 255]).map(|(x, y, _)| (x, y)).collect();
        let data: Vec<&(u32, u32)> = magenta.iter().filter(|(x, _)| *x < legend_x).collect();
        let right = data.iter().map(|p| p.0).max().unwrap();
        let top = data.iter().map(|p| p.1).min().unwrap();
        assert!(
            data.iter().any(|(x, y)| *x + 3 >= right && *y <= top + 3),
            "the top-right corner of the data ({right}, {top}) is covered"
        );
        // in the legend column only the legend's sample line (24 × 2 px)
        let in_legend = magenta.len() - data.len();
        assert!((24..=80).contains(&in_legend), "{in_legend} magenta pixels in the legend column");
        // caption: dark text pixels in the strip, no data there
        let dark_in_caption = img.enumerate_pixels().filter(|(_, y, p)| *y >= 400 && p.0[0] < 150).count();
        assert!(dark_in_caption > 50, "{dark_in_caption} text pixels in the caption strip");
        assert!(magenta.iter().all(|(_, y)| *y < 400));
    }

    #[test]
    fn ticks_show_whole_numbers_without_a_decimal_point() {
        assert_eq!(super::tick(&5.0), "5");
        assert_eq!(super::tick(&2.5), "2.5");
        assert_eq!(super::tick(&0.125), "0.125");
        assert_eq!(super::tick(&-1.0), "-1");
        assert_eq!(super::tick(&-0.0), "0");
        assert_eq!(super::tick(&-1e-17), "0");
    }

    /// Columns and rows with ink in an RGB buffer of width `w` (dark: any channel < 128).
    fn ink(buf: &[u8], w: usize) -> Vec<(usize, usize)> {
        buf.chunks(3).enumerate().filter(|(_, p)| p.iter().any(|c| *c < 128)).map(|(i, _)| (i % w, i / w)).collect()
    }

    fn draw(text: &str, size: f64) -> Vec<(usize, usize)> {
        use plotters::prelude::*;
        super::init_font();
        let (w, h) = (200u32, 40u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = super::Png(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
            root.draw(&Text::new(text.to_string(), (50, 10), ("sans-serif", size).into_font().color(&BLACK))).unwrap();
            root.present().unwrap();
        }
        ink(&buf, w as usize)
    }

    #[test]
    fn png_text_keeps_each_glyphs_side_bearing_and_baseline() {
        use ab_glyph::{Font, ScaleFont};
        let font = ab_glyph::FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).unwrap();
        let scaled = font.as_scaled(15.0);
        // a glyph with a left side bearing starts that far right of the pen
        let l = draw("l", 15.0);
        let lsb = font.outline_glyph(scaled.scaled_glyph('l')).unwrap().px_bounds().min.x as usize;
        assert!(lsb >= 1);
        assert_eq!(l.iter().map(|p| p.0).min(), Some(50 + lsb), "'l' drawn at its bearing");
        // 'n' and 'u' stand on one baseline and reach one x-height
        let nu = draw("nu", 15.0);
        let split = 50 + scaled.h_advance(scaled.glyph_id('n')) as usize;
        let rows = |left: bool| {
            let r: Vec<usize> = nu.iter().filter(|p| (p.0 < split) == left).map(|p| p.1).collect();
            (r.iter().min().copied(), r.iter().max().copied())
        };
        assert_eq!(rows(true), rows(false), "n and u on one line");
    }
}
