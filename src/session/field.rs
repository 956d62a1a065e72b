//! The value function of the goal learner as a UI draws it: [`FieldView`] samples the
//! VFA on a grid with its gradient arrows (RAS §2.3, the value function `V` over the goal
//! plane); [`FieldCache`] keeps the last one until the learners or the slice change. The
//! cache belongs to whoever draws views again and again (the runner); the session holds
//! none, so its state is plain data.

use std::sync::Arc;

use crate::learn::vfa::Vfa;

/// The value function over two goal dimensions, ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldView {
    /// Label of the horizontal axis, with its unit: always `"goal y [m]"`.
    pub x_label: &'static str,
    /// Label of the vertical axis, with its unit: always `"goal z [m]"`.
    pub y_label: &'static str,
    /// Grid coordinates along x (m).
    pub xs: Vec<f64>,
    /// Grid coordinates along y (m).
    pub ys: Vec<f64>,
    /// `V` at `(xs[i], ys[j])`, row-major by `j`.
    pub values: Vec<f64>,
    /// Smallest of `values` (NaNs ignored); 0 when that is not finite.
    pub v_min: f64,
    /// Largest of `values` (NaNs ignored); 0 when that is not finite.
    pub v_max: f64,
    /// Spacing of one grid cell (m) along x and y.
    pub cell: [f64; 2],
    /// Gradient arrows `(origin, tip)` on a coarser grid, scaled so the longest spans
    /// 0.9 of that grid's cell.
    pub arrows: Vec<([f64; 2], [f64; 2])>,
    /// For a 3-D goal space: the φ of the slice shown.
    pub slice_phi_rad: Option<f64>,
}

/// Grid of the value field.
pub const FIELD_GRID: usize = 32;
/// Arrows every this many grid points.
pub const ARROW_EVERY: usize = 4;

impl FieldView {
    /// Samples `vfa` on a `grid × grid` grid (the 3-D goal space at φ = `slice_phi_rad`,
    /// default: the current goal's φ) and scales the gradient arrows.
    pub fn of(vfa: &Vfa, grid: usize, slice_phi_rad: Option<f64>) -> Self {
        let rest: Vec<f64> = slice_phi_rad.into_iter().collect();
        let field = vfa.field(grid, grid, &rest);
        let (nx, ny) = (field.xs.len(), field.ys.len());
        let cell = [
            if nx > 1 { (field.xs[nx - 1] - field.xs[0]) / (nx - 1) as f64 } else { 0.0 },
            if ny > 1 { (field.ys[ny - 1] - field.ys[0]) / (ny - 1) as f64 } else { 0.0 },
        ];
        let (v_min, v_max) =
            field.values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        let gmax = field.gradients.iter().map(|g| g[0].hypot(g[1])).fold(0.0f64, f64::max);
        let mut arrows = Vec::new();
        if gmax > 0.0 && gmax.is_finite() {
            let off = ARROW_EVERY / 2;
            for j in (off..ny).step_by(ARROW_EVERY) {
                for i in (off..nx).step_by(ARROW_EVERY) {
                    let g = field.gradients[j * nx + i];
                    let o = [field.xs[i], field.ys[j]];
                    let s = 0.9 * ARROW_EVERY as f64 / gmax;
                    arrows.push((o, [o[0] + g[0] * s * cell[0], o[1] + g[1] * s * cell[1]]));
                }
            }
        }
        let slice = (vfa.dims().len() > 2).then(|| slice_phi_rad.unwrap_or(vfa.current()[2]));
        Self {
            x_label: "goal y [m]",
            y_label: "goal z [m]",
            xs: field.xs,
            ys: field.ys,
            values: field.values,
            v_min: if v_min.is_finite() { v_min } else { 0.0 },
            v_max: if v_max.is_finite() { v_max } else { 0.0 },
            cell,
            arrows,
            slice_phi_rad: slice,
        }
    }

    /// The value at grid cell `(i, j)`.
    pub fn value(&self, i: usize, j: usize) -> f64 {
        self.values[j * self.xs.len() + i]
    }
}

/// Cache of the value field: recomputed only when the learners or the slice change.
#[derive(Debug, Clone, Default)]
pub struct FieldCache(Option<(FieldKey, Arc<FieldView>)>);

/// What a cached field was computed for: trials reported to the learners, slice bits.
type FieldKey = (usize, u64);

impl FieldCache {
    /// The field of `vfa` after `trials` reported trials at `slice_phi_rad`: the cached one
    /// if it was computed for the same, else computed and kept.
    pub fn get(&mut self, vfa: &Vfa, trials: usize, slice_phi_rad: Option<f64>) -> Arc<FieldView> {
        let key = (trials, slice_phi_rad.map(f64::to_bits).unwrap_or(u64::MAX));
        match &self.0 {
            Some((k, f)) if *k == key => f.clone(),
            _ => {
                let f = Arc::new(FieldView::of(vfa, FIELD_GRID, slice_phi_rad));
                self.0 = Some((key, f.clone()));
                f
            }
        }
    }
}
