//! CSV output of scenario runs: one row per method and time step, with the pose in frame 0 and
//! in W, the measured composite feature `X_s(o)`, the visual error and the commanded twist.

use crate::scenario::Run;
use std::io::Write;
use vcc_core::rigs::RigSetup;
use vcc_core::so3::zyz_from_rotation;

/// The CSV header, in column order. Units: s, m, deg, px, rad, m/s, rad/s.
pub const HEADER: [&str; 33] = [
    "method",
    "t_s",
    "p0_x_m",
    "p0_y_m",
    "p0_z_m",
    "zyz0_phi_deg",
    "zyz0_theta_deg",
    "zyz0_psi_deg",
    "pW_x_m",
    "pW_y_m",
    "pW_z_m",
    "zyzW_phi_deg",
    "zyzW_theta_deg",
    "zyzW_psi_deg",
    "xs_ul_px",
    "xs_vl_px",
    "xs_urv_px",
    "e_ul_px",
    "e_vl_px",
    "e_urv_px",
    "e_wx_rad",
    "e_wy_rad",
    "e_wz_rad",
    "v_x_mps",
    "v_y_mps",
    "v_z_mps",
    "w_x_radps",
    "w_y_radps",
    "w_z_radps",
    "pos_err_m",
    "ang_err_deg",
    "cond",
    "error",
];

/// Writes the samples of `runs` (all methods in one file) as CSV to `out`.
pub fn write_runs<W: Write>(out: W, setup: &RigSetup, runs: &[Run]) -> crate::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    w.write_record(HEADER)?;
    let inv = setup.world.inverse();
    let mut row: Vec<String> = Vec::with_capacity(HEADER.len());
    for run in runs {
        for s in &run.samples {
            row.clear();
            row.push(run.method.name().to_owned());
            row.push(format!("{:.6}", s.t));
            let p_w = inv.apply(&s.pose.p);
            let a0 = zyz_from_rotation(&s.pose.r).map(f64::to_degrees);
            let aw = zyz_from_rotation(&(inv.r * s.pose.r)).map(f64::to_degrees);
            for v in s
                .pose
                .p
                .iter()
                .chain(a0.iter())
                .chain(p_w.iter())
                .chain(aw.iter())
            {
                row.push(format!("{v:.9}"));
            }
            for v in
                s.xs.iter()
                    .chain(s.visual_error.iter())
                    .chain(s.twist.iter())
            {
                row.push(format!("{v:.9}"));
            }
            row.push(format!("{:.9e}", s.pos_err));
            row.push(format!("{:.9e}", s.ang_err_deg));
            row.push(format!("{:.6e}", s.cond));
            row.push(s.error.map(|e| e.to_string()).unwrap_or_default());
            w.write_record(&row)?;
        }
    }
    w.flush().map_err(csv::Error::from)?;
    Ok(())
}
