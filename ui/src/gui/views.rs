//! The drawings of the GUI: pure functions of a [`SessionView`] (and a little UI state).
//! Nothing here computes what the view model already gives.

use eframe::egui::{self, Color32, Pos2, Rect, Shape, Stroke, Ui, Vec2};
use egui_plot::{Arrows, HLine, Heatmap, Line, MarkerShape, Plot, PlotPoint, Points, VLine};
use pourlab::session::view::{CostPoint, FieldView, SessionView};

use crate::front;

/// Exploration trials, the current trajectory, and joint-range bars that are not the worst.
pub const BLUE: Color32 = Color32::from_rgb(40, 110, 200);
/// Test trials (the paper's red dots).
pub const RED: Color32 = Color32::from_rgb(220, 40, 40);
/// Gaps (rejected readings, skipped trials).
pub const GREY: Color32 = Color32::from_rgb(140, 140, 140);
/// The initial trial, the compared session's cost curve and the path of goals tried.
pub const ORANGE: Color32 = Color32::from_rgb(230, 140, 30);
/// The best trial and the best goal.
pub const GREEN: Color32 = Color32::from_rgb(40, 160, 80);

/// A legend as a row of coloured labels above a plot (a legend inside a plot covers its
/// data); returns the height it took.
fn legend_above(ui: &mut Ui, items: &[(Color32, String)]) -> f32 {
    ui.horizontal_wrapped(|ui| {
        for (colour, label) in items {
            ui.colored_label(*colour, label);
        }
    })
    .response
    .rect
    .height()
}

/// The cost per trial: exploration as a line broken at gaps (a single trial between gaps
/// as a dot), noise-free test trials as red dots, gaps as grey crosses on the axis, epoch
/// boundaries as vertical lines; hovering shows the trial's numbers. `compare` overlays
/// the cost curve of a second session.
pub fn cost_plot(ui: &mut Ui, view: &SessionView, compare: Option<&(String, Vec<CostPoint>)>, height: f32) {
    let costs = view.costs.clone();
    let hover = costs.clone();
    let fault_colour = Color32::from_rgb(230, 160, 0);
    let mut items = vec![(BLUE, "— exploration".to_string()), (RED, "• test (noise-free)".to_string())];
    if costs.iter().any(|c| c.cost_g.is_none()) {
        items.push((GREY, "× gap (rejected / skipped)".into()));
    }
    if !view.fault_marks().is_empty() {
        items.push((fault_colour, "• trial with faults".into()));
    }
    let reading_colour = Color32::from_rgb(170, 110, 220);
    if !view.refused_reading_marks().is_empty() {
        items.push((reading_colour, "o reading refused (read again or rejected)".into()));
    }
    items.push((Color32::from_gray(190), "| epoch end".into()));
    if let Some((name, _)) = compare {
        items.push((ORANGE, format!("- - compare: {name}")));
    }
    let height = height - legend_above(ui, &items) - 4.0;
    Plot::new("cost")
        .height(height)
        .x_axis_label("trial")
        .y_axis_label("spilled [g]")
        .include_y(0.0)
        .include_x(0.0)
        .label_formatter(move |h| {
            let (x, y) = match h {
                egui_plot::HoverPosition::NearDataPoint { position, .. } => (position.x, position.y),
                egui_plot::HoverPosition::Elsewhere { position } => (position.x, position.y),
            };
            let n = x.round().max(1.0) as usize;
            match hover.iter().find(|c| c.trial + 1 == n) {
                Some(c) => Some(format!(
                    "trial {n} (epoch {}{})\n{}",
                    c.epoch + 1,
                    if c.test { ", test" } else { "" },
                    c.cost_g
                        .map(|g| format!("measured: spilled {g:.1} g"))
                        .unwrap_or_else(|| format!("{}: gap", c.status.word()))
                )),
                None => Some(format!("trial {x:.0}, {y:.1} g")),
            }
        })
        .show(ui, |p| {
            for run in crate::front::cost_runs(&costs) {
                if run.len() == 1 {
                    p.points(Points::new("exploration", run).color(BLUE).radius(2.5));
                } else {
                    p.line(Line::new("exploration", run).color(BLUE));
                }
            }
            let tests: Vec<[f64; 2]> =
                costs.iter().filter(|c| c.test).filter_map(|c| c.cost_g.map(|g| [(c.trial + 1) as f64, g])).collect();
            p.points(Points::new("test (noise-free)", tests).color(RED).radius(4.0).filled(true));
            let gaps: Vec<[f64; 2]> =
                costs.iter().filter(|c| c.cost_g.is_none()).map(|c| [(c.trial + 1) as f64, 0.0]).collect();
            if !gaps.is_empty() {
                p.points(
                    Points::new("gap (rejected / skipped)", gaps).color(GREY).shape(MarkerShape::Cross).radius(5.0),
                );
            }
            let faults: Vec<[f64; 2]> = view.fault_marks().into_iter().map(|(x, y)| [x, y]).collect();
            if !faults.is_empty() {
                p.points(
                    Points::new("trial with faults", faults)
                        .color(fault_colour)
                        .shape(MarkerShape::Diamond)
                        .radius(6.0),
                );
            }
            let refused: Vec<[f64; 2]> = view.refused_reading_marks().into_iter().map(|(x, y)| [x, y]).collect();
            if !refused.is_empty() {
                p.points(
                    Points::new("reading refused", refused)
                        .color(reading_colour)
                        .shape(MarkerShape::Circle)
                        .filled(false)
                        .radius(8.0),
                );
            }
            for e in &view.epoch_tests {
                p.vline(VLine::new("epoch end", e.trial as f64 + 1.5).color(Color32::from_gray(190)).width(1.0));
            }
            if let Some((name, other)) = compare {
                for run in crate::front::cost_runs(other) {
                    p.line(
                        Line::new(format!("compare: {name}"), run)
                            .color(ORANGE)
                            .style(egui_plot::LineStyle::dashed_dense()),
                    );
                }
            }
        });
}

/// y, z and φ of the current trial against the initial and the best trial, with the tilt
/// check's threshold over its final part and the φ limit.
pub fn trajectory_plots(ui: &mut Ui, view: &SessionView, height: f32) {
    let cur = view.trial.as_ref().and_then(|t| t.trajectory.clone());
    let col = |t: &pourlab::session::safety::Trajectory, i: usize| -> Vec<[f64; 2]> {
        crate::front::column(t, i).map(|(x, y)| [x, y]).collect()
    };
    // one legend for the three plots, above them
    let purple = Color32::from_rgb(160, 90, 200);
    let mut items = Vec::new();
    if let Some(init) = &view.initial {
        items.push((ORANGE, format!("— initial (trial {})", init.trial + 1)));
    }
    if let Some(t) = &view.trial {
        items.push((BLUE, format!("— current (trial {})", t.index + 1)));
    }
    if let Some(best) = &view.best {
        items.push((GREEN, format!("— best (trial {}, {:.1} g)", best.trial + 1, best.cost_g.unwrap_or(f64::NAN))));
    }
    items.push((purple, "— tilt check 5π/8, - - its final part".into()));
    items.push((RED, "- - φ limit".into()));
    let height = height - legend_above(ui, &items) - 4.0;
    let link = egui::Id::unique("traj-link");
    for (i, (name, unit)) in [("y", "m"), ("z", "m"), ("φ", "rad")].into_iter().enumerate() {
        let plot = Plot::new(("traj", i)).height(height / 3.0 - 4.0);
        plot.link_axis(link, [true, false])
            .link_cursor(link, [true, false])
            .y_axis_label(format!("{name} [{unit}]"))
            .x_axis_label(if i == 2 { "t [s]" } else { "" })
            .show(ui, |p| {
                if let Some(init) = &view.initial {
                    p.line(
                        Line::new(format!("initial (trial {})", init.trial + 1), col(&init.trajectory, i + 1))
                            .color(ORANGE),
                    );
                }
                if let Some(best) = &view.best {
                    let label = format!("best (trial {}, {:.1} g)", best.trial + 1, best.cost_g.unwrap_or(f64::NAN));
                    p.line(Line::new(label, col(&best.trajectory, i + 1)).color(GREEN));
                }
                if let Some(t) = &cur {
                    let n = view.trial.as_ref().map(|t| t.index + 1).unwrap_or(0);
                    p.line(Line::new(format!("current (trial {n})"), col(t, i + 1)).color(BLUE).width(2.0));
                    if let Some(ts) = view.trial.as_ref().and_then(|t| t.motion_t_s) {
                        p.vline(VLine::new("now", ts).color(Color32::from_gray(120)));
                    }
                    if i == 2 {
                        let d = t.duration_s();
                        p.vline(
                            VLine::new("tilt check: final part", d * (1.0 - view.setup.tilt_tail_fraction))
                                .color(Color32::from_rgb(160, 90, 200))
                                .style(egui_plot::LineStyle::dashed_loose()),
                        );
                    }
                }
                if i == 2 {
                    p.hline(
                        HLine::new("tilt check 5π/8", view.setup.tilt_threshold_rad)
                            .color(Color32::from_rgb(160, 90, 200)),
                    );
                    p.hline(
                        HLine::new("φ limit", view.setup.phi_limit_rad.max)
                            .color(RED)
                            .style(egui_plot::LineStyle::dashed_dense()),
                    );
                }
            });
    }
}

/// The value function over the goal plane as a heat map with its gradient arrows, the
/// path of explored goals and the current one highlighted.
pub fn value_field_plot(ui: &mut Ui, view: &SessionView, height: f32) {
    let Some(field) = view.learner.field.clone() else {
        ui.label("goals are not learned in this session (shape only): no value function");
        return;
    };
    let path: Vec<[f64; 2]> = view.goals.iter().map(|g| [g.goal[0], g.goal[1]]).collect();
    let current = view.learner.current_goal.clone().filter(|c| c.len() >= 2);
    // the arrows' navy is unreadable as text on the dark panel: a lighter blue
    let mut items = vec![
        (Color32::from_rgb(120, 150, 220), "— grad V (dark arrows)".to_string()),
        (ORANGE, "— goals tried".into()),
    ];
    // once goal learning has ended there is no current goal, only the best one every trial runs at
    if current.is_some() {
        items.push((RED, "• current goal".into()));
    }
    items.push((GREEN, "• best goal".into()));
    let height = height - legend_above(ui, &items) - 4.0;
    Plot::new("field").height(height).data_aspect(1.0).x_axis_label(field.x_label).y_axis_label(field.y_label).show(
        ui,
        |p| {
            p.heatmap(heatmap(&field));
            let (o, t): (Vec<[f64; 2]>, Vec<[f64; 2]>) = field.arrows.iter().copied().unzip();
            p.arrows(Arrows::new("grad V", o, t).color(Color32::from_rgb(20, 40, 90)));
            if path.len() > 1 {
                p.line(Line::new("goals tried", path.clone()).color(ORANGE));
            }
            p.points(Points::new("goals tried", path.clone()).color(ORANGE).radius(2.0));
            if let Some(c) = current.as_ref() {
                p.points(
                    Points::new("current goal", vec![[c[0], c[1]]]).color(RED).radius(6.0).shape(MarkerShape::Diamond),
                );
            }
            let b = view.learner.best_goal;
            p.points(Points::new("best goal", vec![[b[0], b[1]]]).color(GREEN).radius(5.0).shape(MarkerShape::Square));
        },
    );
}

/// The value function's colours, low to high: the lowest is a grey-blue, not the plot's
/// background, so an unexplored (V = 0) region is visibly part of the map.
const FIELD_PALETTE: [Color32; 3] =
    [Color32::from_rgb(70, 78, 92), Color32::from_rgb(120, 170, 230), Color32::from_rgb(20, 60, 160)];

/// The colour of `u` ∈ [0, 1] on [`FIELD_PALETTE`] (piecewise linear, as the heat map).
fn field_colour(u: f64) -> Color32 {
    let u = u.clamp(0.0, 1.0) * (FIELD_PALETTE.len() - 1) as f64;
    let i = (u.floor() as usize).min(FIELD_PALETTE.len() - 2);
    let f = (u - i as f64) as f32;
    let (a, b) = (FIELD_PALETTE[i], FIELD_PALETTE[i + 1]);
    let mix = |x: u8, y: u8| (x as f32 + (y as f32 - x as f32) * f).round() as u8;
    Color32::from_rgb(mix(a.r(), b.r()), mix(a.g(), b.g()), mix(a.b(), b.b()))
}

/// A colour bar under the value-function plot: its range in the heat map's colours.
pub fn field_colour_bar(ui: &mut Ui, view: &SessionView) {
    let Some(field) = view.learner.field.as_ref() else { return };
    ui.horizontal(|ui| {
        ui.small(format!("V {:.3}", field.v_min));
        let (rect, _) = ui.allocate_exact_size(Vec2::new(160.0, 10.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        let n = 32;
        for k in 0..n {
            let x0 = rect.left() + rect.width() * k as f32 / n as f32;
            let x1 = rect.left() + rect.width() * (k + 1) as f32 / n as f32;
            let r = egui::Rect::from_min_max(Pos2::new(x0, rect.top()), Pos2::new(x1, rect.bottom()));
            painter.rect_filled(r, 0.0, field_colour((k as f64 + 0.5) / n as f64));
        }
        ui.small(format!("{:.3} (V: the goal learner's value of a goal, in the reward's units)", field.v_max));
    });
}

fn heatmap(field: &FieldView) -> Heatmap {
    let [dx, dy] = field.cell;
    let mut h = Heatmap::new(field.values.clone(), field.xs.len())
        .at(PlotPoint::new(field.xs[0] - dx / 2.0, field.ys[0] - dy / 2.0))
        .tile_size(dx as f32, dy as f32)
        .palette(&FIELD_PALETTE)
        .show_labels(false)
        .name("V (reward)");
    if field.v_max > field.v_min {
        h = h.range(field.v_min, field.v_max);
    }
    h
}

/// A side view of the pour at step `k` of the trial the view shows: the bottle at its neck
/// (y, z) tilted by φ, the stream's parabola to the rim height, the glass filling, the
/// spill. Numbers come from the view (the pouring model's prediction) and the core's
/// geometry (`stream_points`).
pub fn side_view(ui: &mut Ui, view: &SessionView, k: Option<usize>, size: Vec2) {
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, Color32::from_gray(250));
    let g = &view.setup.geometry;
    // world window: y (m) left to right, z (m) bottom to top
    let ([y0, y1], [z0, z1]) = front::side_window(view);
    let s = (rect.width() / (y1 - y0) as f32).min(rect.height() / (z1 - z0) as f32);
    let to = |y: f64, z: f64| Pos2::new(rect.left() + ((y - y0) as f32) * s, rect.bottom() - ((z - z0) as f32) * s);
    // the glass
    let (gy, r) = (g.glass_center_y_m, g.glass_radius_m);
    let (rim, bottom) = (g.glass_rim_z_m, g.glass_rim_z_m - g.glass_height_m);
    let Some(t) = view.trial.as_ref() else {
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "no trial yet",
            egui::FontId::proportional(14.0),
            GREY,
        );
        return;
    };
    let (traj, pour) = (t.trajectory.as_ref(), t.pour.as_ref());
    let k = match (k, pour) {
        (Some(k), Some(p)) => k.min(p.bottle.len().saturating_sub(1)),
        (None, Some(p)) => p.bottle.len().saturating_sub(1),
        _ => 0,
    };
    let frac = |v: Option<&Vec<f64>>| v.and_then(|v| v.get(k)).copied().unwrap_or(0.0);
    let (in_glass, spilled, bottle) =
        (frac(pour.map(|p| &p.in_glass)), frac(pour.map(|p| &p.spilled)), pour.map_or(1.0, |p| frac(Some(&p.bottle))));
    let level = (in_glass * g.fill_volume_m3 / (std::f64::consts::PI * r * r)).min(g.glass_height_m);
    painter.rect_filled(
        Rect::from_two_pos(to(gy - r, bottom), to(gy + r, bottom + level)),
        0.0,
        Color32::from_rgb(150, 190, 240),
    );
    let wall = Stroke::new(2.0, Color32::from_gray(60));
    painter.line_segment([to(gy - r, rim), to(gy - r, bottom)], wall);
    painter.line_segment([to(gy + r, rim), to(gy + r, bottom)], wall);
    painter.line_segment([to(gy - r, bottom), to(gy + r, bottom)], wall);
    // the spill on the table
    if spilled > 0.0 {
        let w = (spilled * 0.12).max(0.005);
        painter.rect_filled(
            Rect::from_two_pos(to(gy + r + 0.01, bottom), to(gy + r + 0.01 + w, bottom + 0.004)),
            1.0,
            RED,
        );
    }
    if let Some(traj) = traj
        && let Some(sample) = traj.samples.get(k.min(traj.samples.len().saturating_sub(1)))
    {
        let (y, z, phi) = (sample[1], sample[2], sample[3]);
        let dir = g.pour_direction;
        let axis = (dir * phi.sin(), phi.cos());
        let len = 0.14;
        let body_end = (y - axis.0 * len, z - axis.1 * len);
        let half = g.bottle_radius_m;
        let n = (-axis.1, axis.0);
        let corners = [
            to(y + n.0 * half * 0.45, z + n.1 * half * 0.45),
            to(y - n.0 * half * 0.45, z - n.1 * half * 0.45),
            to(body_end.0 - n.0 * half, body_end.1 - n.1 * half),
            to(body_end.0 + n.0 * half, body_end.1 + n.1 * half),
        ];
        // liquid in the bottle: the part of the body next to its bottom
        let fill_end = (body_end.0 + axis.0 * len * bottle * 0.8, body_end.1 + axis.1 * len * bottle * 0.8);
        if bottle > 0.0 {
            painter.add(Shape::convex_polygon(
                vec![
                    to(fill_end.0 + n.0 * half, fill_end.1 + n.1 * half),
                    to(fill_end.0 - n.0 * half, fill_end.1 - n.1 * half),
                    to(body_end.0 - n.0 * half, body_end.1 - n.1 * half),
                    to(body_end.0 + n.0 * half, body_end.1 + n.1 * half),
                ],
                Color32::from_rgb(150, 190, 240),
                Stroke::NONE,
            ));
        }
        painter.add(Shape::closed_line(corners.to_vec(), Stroke::new(2.0, Color32::from_gray(40))));
        let stream = g.stream_points(y, z, bottle * g.fill_volume_m3, phi, 24);
        if stream.len() > 1 {
            let pts: Vec<Pos2> = stream.iter().map(|(sy, sz)| to(*sy, *sz)).collect();
            let land = stream.last().map(|(sy, _)| *sy).unwrap_or(y);
            let c = if g.lands_in_glass(land) { Color32::from_rgb(60, 120, 220) } else { RED };
            painter.add(Shape::line(pts, Stroke::new(2.5, c)));
        }
        painter.circle_filled(to(y, z), 3.0, Color32::BLACK);
    }
    // the arm, seen along x, at the same sample (with an arm model in the gate)
    if let (Some(arm), Some(path)) = (view.setup.arm.as_deref(), t.joints.as_deref())
        && let Some(q) = path.joints_rad.get(k.min(path.joints_rad.len().saturating_sub(1)))
    {
        let pts: Vec<Pos2> = arm.stick_yz(q).iter().map(|p| to(p[0], p[1])).collect();
        painter.add(Shape::line(pts.clone(), Stroke::new(4.0, Color32::from_rgba_unmultiplied(90, 90, 110, 150))));
        for p in &pts[..pts.len() - 1] {
            painter.circle_filled(*p, 3.5, Color32::from_gray(70));
        }
    }
    let fill_g = view.setup.fill_g;
    painter.text(
        rect.left_top() + Vec2::new(6.0, 4.0),
        egui::Align2::LEFT_TOP,
        format!(
            "model (pouring simulation): trial {} · step {k} · in glass {:.0} g · spilled {:.0} g · bottle {:.0} g",
            t.index + 1,
            in_glass * fill_g,
            spilled * fill_g,
            bottle * fill_g
        ),
        egui::FontId::proportional(13.0),
        Color32::from_gray(30),
    );
}

/// The trial's joint path against the limits (with an arm model in the gate): one bar per
/// joint over its whole range, the margin at both ends shaded red, the range the path
/// sweeps in blue (red for the joint closest to a limit), and the numbers beside it.
pub fn joint_bars(ui: &mut Ui, view: &SessionView) {
    let (Some(arm), Some(path)) = (view.setup.arm.as_deref(), view.trial.as_ref().and_then(|t| t.joints.as_deref()))
    else {
        return;
    };
    ui.heading("joints (this trial's trajectory)");
    let margin_colour = Color32::from_rgb(240, 190, 190);
    for r in front::joint_rows(arm, path) {
        ui.horizontal(|ui| {
            ui.monospace(r.name);
            let (rect, _) = ui.allocate_exact_size(egui::vec2(150.0, 12.0), egui::Sense::hover());
            let painter = ui.painter_at(rect);
            let x = |deg: f64| rect.left() + (((deg - r.min_deg) / (r.max_deg - r.min_deg)) as f32) * rect.width();
            painter.rect_filled(rect, 2.0, Color32::from_gray(232));
            let m = arm.margin_deg;
            painter.rect_filled(
                Rect::from_x_y_ranges(rect.left()..=x(r.min_deg + m), rect.y_range()),
                0.0,
                margin_colour,
            );
            painter.rect_filled(
                Rect::from_x_y_ranges(x(r.max_deg - m)..=rect.right(), rect.y_range()),
                0.0,
                margin_colour,
            );
            let (a, b) = (x(r.low_deg), x(r.high_deg).max(x(r.low_deg) + 2.0));
            let colour = if r.worst { RED } else { BLUE };
            painter.rect_filled(Rect::from_x_y_ranges(a..=b, rect.y_range().shrink(2.0)), 1.0, colour);
            ui.small(format!(
                "{:.0}…{:.0}° of {:.0}…{:.0}° · {:.0}° to a limit · {:.0} of {:.0}°/s",
                r.low_deg, r.high_deg, r.min_deg, r.max_deg, r.margin_deg, r.speed_deg_s.0, r.speed_deg_s.1
            ));
        });
    }
    ui.small(front::joint_summary(arm, path));
}
