//! PNG plot of a UR5 run ([`crate::ur5_scenario`]): the visual position and orientation of the
//! end-effector marker and of the reference over time, the visual error, the joint torques and
//! the evolution of the parameter estimate.
//!
//! Drawn with `plotters` exactly like [`crate::plot`] (same bitmap rendering, PNG writer and font
//! handling: the font comes from [`crate::plot::FONT_ENV`] or the system, and without one the
//! figure is drawn without text).
//!
//! Units: time in s, features in px, orientations in rad, torques in N m, masses as ratios to
//! the nominal model.

use std::path::Path;

use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::plot::{Area, DrawResult, Ink, plot_error, render_png};
use crate::ur5_scenario::{Task, Ur5Record, Ur5Run};

/// Size of the UR5 figure, px.
pub const UR5_SIZE: (u32, u32) = (1200, 1200);

/// Largest number of points drawn per curve.
const MAX_POINTS: usize = 2500;

const XYZ: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

const JOINTS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// The colour halfway to white.
fn lighten(c: RGBColor) -> RGBColor {
    let f = |v: u8| v + (255 - v) / 2;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// How a curve is stroked.
#[derive(Clone, Copy)]
enum Stroke {
    Solid(u32),
    Dashed(u32),
}

struct Curve {
    name: String,
    color: RGBColor,
    stroke: Stroke,
    y: Vec<f64>,
}

struct Panel {
    caption: String,
    unit: &'static str,
    curves: Vec<Curve>,
}

/// Plots a run as a `1200 x 1200` PNG in three rows of two panels:
/// 1. the visual position `X_s(o)` (`u_l`, `v_l`, `u_rv`, px) of the end-effector marker
///    (solid) and of the reference `X_sd` (dashed; for tracking the target plus the offset, with
///    the target itself thin), and the visual orientation `log(R_s R_s(0)^T)` (rad) of both;
/// 2. the visual error `X_s(o) - X_sd` (px) and `log(R_s R_sd^T)` (rad), noise-free;
/// 3. the joint torques (N m) and the parameter estimate: the link masses `m_hat_i / m_nom,i`
///    and `|Theta_hat - Theta_hat(0)| / |Theta_hat(0)|`.
///
/// [`Error::InvalidField`] if the run has no records, [`Error::Plot`] if drawing fails.
pub fn plot_ur5(path: &Path, run: &Ur5Run, title: &str, subtitle: &str) -> Result<()> {
    plot_ur5_with(path, run, title, subtitle, Ink::detect())
}

pub(crate) fn plot_ur5_with(
    path: &Path,
    run: &Ur5Run,
    title: &str,
    subtitle: &str,
    ink: Ink,
) -> Result<()> {
    if run.records.is_empty() {
        return Err(Error::invalid(
            "records",
            "the run kept no records (record_every = 0)",
        ));
    }
    draw(path, run, title, subtitle, ink).map_err(|e| plot_error(path, &e))
}

fn comp(
    recs: &[Ur5Record],
    f: impl Fn(&Ur5Record) -> [f64; 3],
    names: [&str; 3],
    suffix: &str,
    stroke: Stroke,
) -> Vec<Curve> {
    let vals: Vec<[f64; 3]> = recs.iter().map(f).collect();
    (0..3)
        .map(|k| Curve {
            name: format!("{}{suffix}", names.get(k).copied().unwrap_or("")),
            color: XYZ.get(k).copied().unwrap_or(BLACK),
            stroke,
            y: vals
                .iter()
                .map(|v| v.get(k).copied().unwrap_or(f64::NAN))
                .collect(),
        })
        .collect()
}

fn draw(path: &Path, run: &Ur5Run, title: &str, subtitle: &str, ink: Ink) -> DrawResult {
    let r = &run.records;
    let t: Vec<f64> = r.iter().map(|x| x.t).collect();
    let tracking = matches!(run.task, Task::Track { .. });
    let uv = ["u_l", "v_l", "u_rv"];
    let xyz = ["x", "y", "z"];
    let mut pos = comp(r, |x| x.xs.into(), uv, "", Stroke::Solid(2));
    pos.extend(comp(
        r,
        |x| x.xs_des.into(),
        uv,
        " desired",
        Stroke::Dashed(2),
    ));
    if tracking {
        for mut c in comp(r, |x| x.xs_target.into(), uv, " target", Stroke::Solid(1)) {
            c.name = String::new();
            c.color = lighten(c.color);
            pos.push(c);
        }
        if let Some(c) = pos.last_mut() {
            c.name = "target (no offset)".to_owned();
        }
    }
    let mut rot = comp(r, |x| x.rot.into(), xyz, "", Stroke::Solid(2));
    rot.extend(comp(
        r,
        |x| x.rot_des.into(),
        xyz,
        " desired",
        Stroke::Dashed(2),
    ));
    let e_lin = comp(r, |x| [x.e[0], x.e[1], x.e[2]], uv, "", Stroke::Solid(2));
    let e_ang = comp(r, |x| [x.e[3], x.e[4], x.e[5]], xyz, "", Stroke::Solid(2));
    let tau: Vec<Curve> = (0..6)
        .map(|j| Curve {
            name: format!("tau_{}", j + 1),
            color: JOINTS.get(j).copied().unwrap_or(BLACK),
            stroke: Stroke::Solid(2),
            y: r.iter()
                .map(|x| x.tau.get(j).copied().unwrap_or(f64::NAN))
                .collect(),
        })
        .collect();
    let m0: Vec<f64> = (0..6)
        .map(|i| run.theta0.get(10 * i).copied().unwrap_or(f64::NAN))
        .collect();
    let mut theta: Vec<Curve> = (0..6)
        .map(|i| Curve {
            name: format!("m_{} / m_nom", i + 1),
            color: JOINTS.get(i).copied().unwrap_or(BLACK),
            stroke: Stroke::Solid(2),
            y: r.iter()
                .map(|x| {
                    x.masses.get(i).copied().unwrap_or(f64::NAN) / m0.get(i).copied().unwrap_or(1.0)
                })
                .collect(),
        })
        .collect();
    theta.push(Curve {
        name: "|dTheta| / |Theta_0|".to_owned(),
        color: RGBColor(40, 40, 40),
        stroke: Stroke::Dashed(2),
        y: r.iter().map(|x| 1.0 + x.theta_dev).collect(),
    });
    let ref_name = if tracking { "target + offset" } else { "goal" };
    let panels = [
        Panel {
            caption: format!("visual position X_s(o): end effector (solid), {ref_name} (dashed)"),
            unit: "px",
            curves: pos,
        },
        Panel {
            caption: "visual orientation log(R_s R_s(0)^T): end effector, desired".to_owned(),
            unit: "rad",
            curves: rot,
        },
        Panel {
            caption: "visual error X_s(o) - X_sd(o) (noise-free)".to_owned(),
            unit: "px",
            curves: e_lin,
        },
        Panel {
            caption: "visual error log(R_s R_sd^T) (noise-free)".to_owned(),
            unit: "rad",
            curves: e_ang,
        },
        Panel {
            caption: "joint torques".to_owned(),
            unit: "N m",
            curves: tau,
        },
        Panel {
            caption: "parameter estimate: m_hat_i / m_nom,i; 1 + |dTheta|/|Theta_0| (dashed)"
                .to_owned(),
            unit: "ratio",
            curves: theta,
        },
    ];
    render_png(path, UR5_SIZE, |root| {
        let (head, body) = root.split_vertically(58);
        if ink.text {
            head.draw(&Text::new(title.to_owned(), (14, 8), ink.font(22.0)))?;
            head.draw(&Text::new(subtitle.to_owned(), (14, 34), ink.font(15.0)))?;
        }
        for (area, p) in body.split_evenly((3, 2)).iter().zip(&panels) {
            panel(area, ink, &p.caption, p.unit, &t, &p.curves)?;
        }
        Ok(())
    })
}

/// Runs of finite points, each thinned to about `MAX_POINTS` per full series.
fn segments(t: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let step = t.len().div_ceil(MAX_POINTS).max(1);
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let n = t.len();
    for (k, (&a, &b)) in t.iter().zip(y).enumerate() {
        if a.is_finite() && b.is_finite() {
            if k % step == 0 || k + 1 == n {
                cur.push((a, b));
            }
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn range<'a>(values: impl IntoIterator<Item = &'a f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !(lo <= hi) {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.06 * span
    } else {
        0.5 * lo.abs().max(1e-9)
    };
    (lo - pad, hi + pad)
}

fn panel(
    area: &Area<'_>,
    ink: Ink,
    caption: &str,
    y_desc: &str,
    t: &[f64],
    curves: &[Curve],
) -> DrawResult {
    let t_end = t.last().copied().filter(|v| *v > 0.0).unwrap_or(1.0);
    let (lo, hi) = range(curves.iter().flat_map(|c| c.y.iter()));
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(16)
        .x_label_area_size(if ink.text { 36 } else { 6 })
        .y_label_area_size(if ink.text { 74 } else { 6 });
    if ink.text {
        builder.caption(caption, ink.font(15.0));
    }
    let mut chart = builder.build_cartesian_2d(0f64..t_end, lo..hi)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210));
    if ink.text {
        mesh.x_desc("t (s)")
            .y_desc(y_desc)
            .label_style(ink.font(14.0))
            .axis_desc_style(ink.font(14.0));
    } else {
        mesh.x_labels(0)
            .y_labels(0)
            .label_style(ink.font(13.0))
            .axis_desc_style(ink.font(13.0));
    }
    mesh.draw()?;
    if lo < 0.0 && hi > 0.0 {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (t_end, 0.0)],
            RGBColor(120, 120, 120).stroke_width(1),
        )))?;
    }
    for c in curves {
        let (width, dashed) = match c.stroke {
            Stroke::Solid(w) => (w, false),
            Stroke::Dashed(w) => (w, true),
        };
        let style = c.color.stroke_width(width);
        for (k, seg) in segments(t, &c.y).into_iter().enumerate() {
            let pieces: Vec<PathElement<(f64, f64)>> = if let [p] = seg.as_slice() {
                vec![PathElement::new(vec![*p, *p], style)]
            } else {
                seg.windows(2)
                    .enumerate()
                    .filter(|(i, _)| !dashed || i % 3 != 2)
                    .map(|(_, w)| PathElement::new(w.to_vec(), style))
                    .collect()
            };
            let drawn = chart.draw_series(pieces)?;
            if k == 0 && !c.name.is_empty() {
                drawn
                    .label(c.name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
            }
        }
    }
    if ink.text && curves.iter().any(|c| !c.name.is_empty()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font(ink.font(11.0))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ur5_scenario::{ControllerKind, Ur5Config, Ur5Scene, run_ur5};
    use vcc_core::rigs::rig_o;

    #[test]
    fn plots_a_short_tracking_run_with_and_without_text() {
        let s = rig_o().unwrap();
        let scene = Ur5Scene::new("o", s, s).unwrap();
        let mut cfg = Ur5Config::new(ControllerKind::Smc, 0.3);
        cfg.record_every = 5;
        let run = run_ur5(&scene, Task::paper_track(), &cfg).unwrap();
        let dir = std::env::temp_dir().join(format!("vcc-ur5-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for text in [false, true] {
            if text && crate::plot::font_path().is_none() {
                continue;
            }
            let p = dir.join(format!("track-{text}.png"));
            plot_ur5_with(&p, &run, "title", "subtitle", Ink::new(text)).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.starts_with(b"\x89PNG"));
            assert!(bytes.len() < 300_000, "{} bytes", bytes.len());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
