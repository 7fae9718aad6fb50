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
use crate::plot::{DrawResult, Ink, PALETTE, plot_error, render_png};
use crate::plot_common::{Curve, Look, Panel, Stroke, time_panel, xyz_curves};
use crate::ur5_scenario::{Task, Ur5Record, Ur5Run};

/// Size of the UR5 figure, px.
pub const UR5_SIZE: (u32, u32) = (1200, 1200);

/// The look of the UR5 figure's panels: the dashes of dashed curves are cut from the points, so
/// more of them are kept than in the scenario figures.
const LOOK: Look = Look {
    caption: 15.0,
    legend: 11.0,
    max_points: 2500,
};

/// The colour halfway to white.
fn lighten(c: RGBColor) -> RGBColor {
    let f = |v: u8| v + (255 - v) / 2;
    RGBColor(f(c.0), f(c.1), f(c.2))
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

fn draw(path: &Path, run: &Ur5Run, title: &str, subtitle: &str, ink: Ink) -> DrawResult {
    let r = &run.records;
    let t: Vec<f64> = r.iter().map(|x| x.t).collect();
    let tracking = matches!(run.task, Task::Track { .. });
    let uv = ["u_l", "v_l", "u_rv"];
    let xyz = ["x", "y", "z"];
    let comp = |f: fn(&Ur5Record) -> [f64; 3], names, suffix, stroke| {
        xyz_curves(&t, r, f, names, suffix, stroke)
    };
    // The end effector's curves (solid) followed by the desired ones (dashed).
    let with_desired = |f: fn(&Ur5Record) -> [f64; 3], f_des: fn(&Ur5Record) -> [f64; 3], names| {
        let mut c = comp(f, names, "", Stroke::Solid(2));
        c.extend(comp(f_des, names, " desired", Stroke::Dashed(2)));
        c
    };
    let mut pos = with_desired(|x| x.xs.into(), |x| x.xs_des.into(), uv);
    if tracking {
        for mut c in comp(|x| x.xs_target.into(), uv, " target", Stroke::Solid(1)) {
            c.name = String::new();
            c.color = lighten(c.color);
            pos.push(c);
        }
        if let Some(c) = pos.last_mut() {
            c.name = "target (no offset)".to_owned();
        }
    }
    let rot = with_desired(|x| x.rot.into(), |x| x.rot_des.into(), xyz);
    let e_lin = comp(|x| [x.e[0], x.e[1], x.e[2]], uv, "", Stroke::Solid(2));
    let e_ang = comp(|x| [x.e[3], x.e[4], x.e[5]], xyz, "", Stroke::Solid(2));
    let joint = |j: usize, name: String, y: Vec<f64>| Curve {
        t: &t,
        y,
        name,
        color: PALETTE[j % PALETTE.len()],
        stroke: Stroke::Solid(2),
    };
    let tau: Vec<Curve> = (0..6)
        .map(|j| {
            let y = r
                .iter()
                .map(|x| x.tau.get(j).copied().unwrap_or(f64::NAN))
                .collect();
            joint(j, format!("tau_{}", j + 1), y)
        })
        .collect();
    let m0: Vec<f64> = (0..6)
        .map(|i| run.theta0.get(10 * i).copied().unwrap_or(f64::NAN))
        .collect();
    let mut theta: Vec<Curve> = (0..6)
        .map(|i| {
            let y = r
                .iter()
                .map(|x| {
                    x.masses.get(i).copied().unwrap_or(f64::NAN) / m0.get(i).copied().unwrap_or(1.0)
                })
                .collect();
            joint(i, format!("m_{} / m_nom", i + 1), y)
        })
        .collect();
    theta.push(Curve {
        t: &t,
        y: r.iter().map(|x| 1.0 + x.theta_dev).collect(),
        name: "|dTheta| / |Theta_0|".to_owned(),
        color: RGBColor(40, 40, 40),
        stroke: Stroke::Dashed(2),
    });
    let ref_name = if tracking { "target + offset" } else { "goal" };
    let panels = [
        Panel::linear(
            format!("visual position X_s(o): end effector (solid), {ref_name} (dashed)"),
            "px",
            pos,
        ),
        Panel::linear(
            "visual orientation log(R_s R_s(0)^T): end effector, desired",
            "rad",
            rot,
        ),
        Panel::linear("visual error X_s(o) - X_sd(o) (noise-free)", "px", e_lin),
        Panel::linear("visual error log(R_s R_sd^T) (noise-free)", "rad", e_ang),
        Panel::linear("joint torques", "N m", tau),
        Panel::linear(
            "parameter estimate: m_hat_i / m_nom,i; 1 + |dTheta|/|Theta_0| (dashed)",
            "ratio",
            theta,
        ),
    ];
    render_png(path, UR5_SIZE, |root| {
        let (head, body) = root.split_vertically(58);
        if ink.text {
            head.draw(&Text::new(title.to_owned(), (14, 8), ink.font(22.0)))?;
            head.draw(&Text::new(subtitle.to_owned(), (14, 34), ink.font(15.0)))?;
        }
        for (area, p) in body.split_evenly((3, 2)).iter().zip(&panels) {
            time_panel(area, ink, LOOK, p)?;
        }
        Ok(())
    })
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
