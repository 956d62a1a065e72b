//! `pourlab fit-demo` and `pourlab rollout`: a recorded demonstration in, a DMP set out,
//! and back again (RAS Fig. 8B, Humanoids Fig. 3).

use std::path::Path;

use anyhow::{Context, Result, bail};
use pourlab::dmp::{DmpParams, DmpSet, Order};
use pourlab::lfd::{self, FitMethod, MIN_SAMPLES};

/// A demonstration as read from CSV: a time column and one column per DOF.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// Column names of the DOFs (header, without `t`).
    pub names: Vec<String>,
    /// Time stamps (s), strictly increasing.
    pub t: Vec<f64>,
    /// One series per DOF.
    pub columns: Vec<Vec<f64>>,
}

/// Relative spread of the sample spacing below which timestamps count as uniform.
pub const UNIFORM_TOLERANCE: f64 = 1e-3;

/// Reads and checks a demonstration CSV: header `t,<dof>,…`, numbers only, finite,
/// strictly increasing `t`, at least [`MIN_SAMPLES`] rows. Errors name line and column.
pub fn read_demo(path: &Path) -> Result<Demo> {
    let text = crate::files::read_expecting(path, crate::files::FileKind::Demonstration, "this command")?;
    if text.trim().is_empty() {
        bail!(
            "{}: the file is empty; a demonstration is a CSV with the header t,y,z,phi and one row per sample",
            path.display()
        );
    }
    let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let headers = rdr.headers().with_context(|| format!("{}: reading the header", path.display()))?.clone();
    let names: Vec<String> = headers.iter().map(str::to_string).collect();
    match names.first().map(String::as_str) {
        Some("t") => {}
        Some(other) => {
            bail!("{}: line 1: the first column must be `t` (time in seconds), found `{other}`", path.display())
        }
        None => bail!("{}: line 1: no header; expected t,y,z,phi", path.display()),
    }
    if names.len() < 2 {
        bail!("{}: line 1: no DOF columns after `t` (expected e.g. t,y,z,phi)", path.display());
    }
    let mut t = Vec::new();
    let mut columns = vec![Vec::new(); names.len() - 1];
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = rec.with_context(|| format!("{}: line {line}: malformed CSV record", path.display()))?;
        if rec.len() != names.len() {
            bail!("{}: line {line}: {} fields, the header has {}", path.display(), rec.len(), names.len());
        }
        for (j, field) in rec.iter().enumerate() {
            let v: f64 = field.parse().map_err(|_| {
                anyhow::anyhow!("{}: line {line}, column `{}`: `{field}` is not a number", path.display(), names[j])
            })?;
            if !v.is_finite() {
                bail!("{}: line {line}, column `{}`: {v} is not finite", path.display(), names[j]);
            }
            if j == 0 {
                if let Some(&prev) = t.last()
                    && v <= prev
                {
                    bail!("{}: line {line}: time {v} s does not come after the previous {prev} s", path.display());
                }
                t.push(v);
            } else {
                columns[j - 1].push(v);
            }
        }
    }
    if t.len() < MIN_SAMPLES {
        bail!("{}: {} samples; a demonstration needs at least {MIN_SAMPLES}", path.display(), t.len());
    }
    Ok(Demo { names: names[1..].to_vec(), t, columns })
}

/// Result of fitting: the DMP set and one RMS error per DOF.
pub struct FitReport {
    /// One DMP per demonstration column on shared parameters: `dt_s` the mean sample spacing,
    /// `steps` the number of samples, the rest from [`FitOptions`] and the simulation defaults.
    pub set: DmpSet,
    /// RMS reproduction error per DOF.
    pub rms: Vec<(String, f64)>,
    /// Set when the timestamps were not uniform and the demo was resampled.
    pub resampled: Option<String>,
    /// Least squares: the solver used and the estimated condition number of `AᵀA`.
    pub least_squares: Option<(lfd::LsSolver, f64)>,
}

/// Options of `fit-demo`, from its command line; `dt_s` and `steps` come from the data, every
/// other DMP parameter from `DmpParams::simulation`.
pub struct FitOptions {
    /// DMP order: second (RAS eq. 1) or third (Humanoids eq. 4, filtered output).
    pub order: Order,
    /// Kernels per DOF (the weights each DMP gets); with `sigma_d` unset it also sets their width.
    pub kernels: usize,
    /// How the weights are regressed: least squares, recursive least squares or locally weighted.
    pub method: FitMethod,
    /// Temporal scaling τ (s).
    pub tau_s: f64,
    /// Kernel width; `None` = 0.6 × the centre spacing in phase (Table 1's ratio).
    pub sigma_d: Option<f64>,
}

/// Fits one DMP per column of `demo`.
pub fn fit(demo: &Demo, opts: &FitOptions) -> Result<FitReport> {
    let n = demo.t.len();
    let span = demo.t[n - 1] - demo.t[0];
    let dts: Vec<f64> = demo.t.windows(2).map(|w| w[1] - w[0]).collect();
    let mean_dt = span / (n - 1) as f64;
    let (lo, hi) = dts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    let uniform = (hi - lo) <= UNIFORM_TOLERANCE * mean_dt;
    let mut resampled = None;
    let columns: Vec<Vec<f64>> = if uniform {
        demo.columns.clone()
    } else {
        resampled = Some(format!(
            "timestamps are unevenly spaced (steps from {lo:.5} s to {hi:.5} s); resampled linearly to {n} uniform samples, dt = {mean_dt:.5} s"
        ));
        demo.columns.iter().map(|c| lfd::resample_uniform(&demo.t, c, n).map(|(_, v)| v)).collect::<Result<_, _>>()?
    };
    let alpha = DmpParams::simulation().alpha;
    let sigma_d = match opts.sigma_d {
        Some(s) => s,
        None => {
            let x_end = (-alpha * span / opts.tau_s).exp();
            0.6 * (1.0 - x_end) / (opts.kernels.max(2) - 1) as f64
        }
    };
    let params = DmpParams {
        order: opts.order,
        kernels: opts.kernels,
        dt_s: mean_dt,
        steps: n,
        tau_s: opts.tau_s,
        sigma_d,
        ..DmpParams::simulation()
    };
    params.validate().context("DMP parameters for this demonstration")?;
    let named: Vec<(&str, &[f64])> =
        demo.names.iter().map(String::as_str).zip(columns.iter().map(Vec::as_slice)).collect();
    let fitted = lfd::fit_set(&params, &named, opts.method).context("fitting the demonstration")?;
    let rms = fitted.dofs.iter().map(|d| (d.spec.name.clone(), d.rms_error)).collect();
    let dofs = fitted.dofs.into_iter().map(|d| d.spec).collect();
    Ok(FitReport { set: DmpSet { params, dofs }, rms, resampled, least_squares: fitted.least_squares })
}

/// Writes a DMP set as pretty RON.
pub fn write_set(path: &Path, set: &DmpSet) -> Result<()> {
    let text = ron::ser::to_string_pretty(set, ron::ser::PrettyConfig::default()).context("serialising the DMP set")?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Reads a DMP set from RON; errors name line and column.
pub fn read_set(path: &Path) -> Result<DmpSet> {
    let text = crate::files::read_expecting(path, crate::files::FileKind::DmpSet, "this command")?;
    let set: DmpSet = ron::from_str(&text).map_err(|e| {
        let (line, col, msg) = pourlab::error::ron_error(&e, &text);
        anyhow::anyhow!("{}:{line}:{col}: {msg}", path.display())
    })?;
    set.validate().with_context(|| format!("{}: invalid DMP set", path.display()))?;
    Ok(set)
}

/// Integrates a DMP set and writes `t,<dof>…` positions as CSV.
pub fn rollout(set: &DmpSet, out: &Path) -> Result<usize> {
    let tracks = set.rollout().context("integrating the DMP set")?;
    let mut w = csv::Writer::from_path(out).with_context(|| format!("creating {}", out.display()))?;
    let mut header = vec!["t".to_string()];
    header.extend(set.dofs.iter().map(|d| d.name.clone()));
    w.write_record(&header)?;
    let steps = set.params.steps;
    for i in 0..steps {
        let mut row = vec![format!("{:.6}", i as f64 * set.params.dt_s)];
        row.extend(tracks.iter().map(|tr| format!("{:.9}", tr.position[i])));
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(steps)
}
