//! `vcc jacobian`: the composite feature `X_s`, the linear Jacobian `J_X` and its diagnostics at
//! one point (docs/method.md §2.1, §2.2, §2.4).

use std::io::Write;

use clap::{Args, ValueEnum};
use serde_json::{Value, json};
use vcc_core::linalg::cond3;
use vcc_core::pose::Pose;
use vcc_core::vcc::{VccModel, finite_difference_jacobian};
use vcc_core::{Mat3, Vec3};

use super::{Failure, RigArg};

/// Long help of `vcc jacobian`.
pub const LONG_ABOUT: &str = "\
X_s, the linear Jacobian J_X and its determinant, conditioning and validity at one point \
(docs/method.md §2.1, §2.2, §2.4).

Prints, for the point p:
  * X_s = (u_l, v_l, u_rv) in px: the left pixel and the virtual-camera column (eq 6);
  * J_X = dX_s/dp in px/m (eqs 8-9). With --frame 0 (default) p and the Jacobian's columns are \
in frame 0; with --frame world p is given in the rig's task frame W (p_0 = R_0W p_W + t_0W) and \
the columns are W coordinates, J_X R_0W;
  * det J_X in px^3/m^3, from the closed form of docs/method.md §2.4 (exact for zero virtual skew) \
and numerically; it is the same in both frames;
  * cond(J_X), the 2-norm condition number (flagged near-singular above 1e3, refused above 1e6);
  * the left depth Z and the virtual depth D in m (and the right depth);
  * whether the point is valid for control (Z >= 0.05 m in both cameras and D >= 0.02 m: D <= 0 \
is at or beyond the virtual focal plane, the plane through the right centre parallel to the \
left optical axis) and, if not, why;
  * the largest absolute difference (px/m) between the analytic J_X and a central \
finite-difference Jacobian of X_s.

An invalid point is a result, not a failure: the command exits 0 and reports valid = false with \
the reason, and whatever could still be computed. Bad arguments and unreadable or invalid rig \
files exit 2.";

/// The frame in which `--point` is given and the Jacobian's columns are expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Frame {
    /// Frame 0, the rig reference (the paper's 0_w).
    #[value(name = "0", alias = "frame0")]
    Zero,
    /// The rig's task frame W (p_0 = R_0W p_W + t_0W); Jacobian columns J_X R_0W.
    #[value(name = "world", alias = "w")]
    World,
}

impl Frame {
    fn name(self) -> &'static str {
        match self {
            Frame::Zero => "0",
            Frame::World => "world",
        }
    }
}

/// Arguments of `vcc jacobian`.
#[derive(Debug, Clone, Args)]
pub struct JacobianArgs {
    #[command(flatten)]
    rig: RigArg,
    /// The point p = x,y,z in m, in the frame given by --frame (e.g.
    /// `--point -0.0353553391,0.1,0.3181980515`).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    point: Vec3,
    /// Frame of --point and of the Jacobian's columns: `0` = frame 0 (rig reference), `world` =
    /// the rig's task frame W (columns J_X R_0W).
    #[arg(long, value_enum, default_value_t = Frame::Zero)]
    frame: Frame,
    /// Print one JSON object instead of the human-readable report (numbers in m, px, px/m;
    /// matrices as arrays of rows; null where a value cannot be computed).
    #[arg(long)]
    json: bool,
    /// Step of the central finite differences, m.
    #[arg(long, value_name = "M", default_value_t = 1e-6, value_parser = parse_step)]
    fd_step: f64,
}

fn parse_point(s: &str) -> Result<Vec3, String> {
    parse_vec3(s, "m")
}

/// Parses `x,y,z`: three comma-separated finite numbers (in `unit`, for the message).
pub(crate) fn parse_vec3(s: &str, unit: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || format!("expected x,y,z (three comma-separated numbers, {unit}), got `{s}`");
    let [x, y, z] = parts.as_slice() else {
        return Err(bad());
    };
    let num = |t: &str| match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("coordinate `{t}` must be finite, got {v}")),
        Err(_) => Err(bad()),
    };
    Ok(Vec3::new(num(x)?, num(y)?, num(z)?))
}

fn parse_step(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(h) if h.is_finite() && h > 0.0 => Ok(h),
        _ => Err(format!("expected a positive step in m, got `{s}`")),
    }
}

/// Everything `vcc jacobian` reports; `Err` holds why a quantity could not be computed.
struct Report {
    rig_name: String,
    rig_source: String,
    frame: Frame,
    point: Vec3,
    p0: Vec3,
    z: f64,
    z_right: f64,
    d: f64,
    validity: Result<bool, vcc_core::Error>,
    features: Result<Vec3, vcc_core::Error>,
    jacobian: Result<Mat3, vcc_core::Error>,
    det_closed: f64,
    cond: Option<f64>,
    fd_step: f64,
    fd_max_abs: Option<f64>,
    warn_cond: f64,
    max_cond: f64,
    zero_virtual_skew: bool,
}

/// Runs `vcc jacobian`.
pub fn run(args: &JacobianArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = args.rig.load()?;
    let model = VccModel::from_setup(&doc.setup).map_err(|e| {
        Failure::usage(anyhow::anyhow!(
            "--rig {}: the VCC model cannot be built: {e}",
            args.rig.rig
        ))
    })?;
    let world = match args.frame {
        Frame::Zero => Pose::IDENTITY,
        Frame::World => doc.setup.world,
    };
    let p0 = world.apply(&args.point);
    let to_frame = |j: Mat3| j * world.r;
    let jacobian = model.jacobian(&p0).map(to_frame);
    let cond = jacobian.as_ref().ok().and_then(|j| cond3(j).ok());
    let fd_max_abs = jacobian.as_ref().ok().and_then(|j| {
        finite_difference_jacobian(
            |q| model.features_from_point(&world.apply(q)),
            &args.point,
            args.fd_step,
        )
        .ok()
        .map(|fd| (fd - j).abs().max())
    });
    let limits = *model.limits();
    let report = Report {
        rig_name: doc.name,
        rig_source: args.rig.source(),
        frame: args.frame,
        point: args.point,
        p0,
        z: model.left_depth(&p0),
        z_right: model.rig().right.depth(&p0),
        d: model.virtual_depth(&p0),
        validity: model
            .jacobian_checked(&p0)
            .map(|(_, check)| check.near_singular),
        features: model.features_from_point(&p0),
        jacobian,
        det_closed: model.determinant(&p0),
        cond,
        fd_step: args.fd_step,
        fd_max_abs,
        warn_cond: limits.warn_cond,
        max_cond: limits.max_cond,
        zero_virtual_skew: model.k_v().skew == 0.0,
    };
    if args.json {
        let text = serde_json::to_string_pretty(&report.to_json())
            .map_err(|e| Failure::other(e.into()))?;
        writeln!(out, "{text}")?;
    } else {
        report.write_human(out)?;
    }
    Ok(())
}

fn finite_or_null(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn vec_json(v: &Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

fn mat_json(m: &Mat3) -> Value {
    Value::Array(
        (0..3)
            .map(|i| json!([m[(i, 0)], m[(i, 1)], m[(i, 2)]]))
            .collect(),
    )
}

impl Report {
    fn near_singular(&self) -> bool {
        match self.validity {
            Ok(flag) => flag,
            Err(_) => self.cond.is_some_and(|c| c > self.warn_cond),
        }
    }

    fn det_numeric(&self) -> Option<f64> {
        self.jacobian.as_ref().ok().map(|j| j.determinant())
    }

    fn to_json(&self) -> Value {
        json!({
            "rig": { "name": self.rig_name, "source": self.rig_source },
            "frame": self.frame.name(),
            "point": vec_json(&self.point),
            "point_frame0": vec_json(&self.p0),
            "valid": self.validity.is_ok(),
            "reason": self.validity.as_ref().err().map(ToString::to_string),
            "near_singular": self.near_singular(),
            "left_depth": self.z,
            "right_depth": self.z_right,
            "virtual_depth": self.d,
            "features": self.features.as_ref().ok().map(vec_json),
            "features_error": self.features.as_ref().err().map(ToString::to_string),
            "jacobian": self.jacobian.as_ref().ok().map(mat_json),
            "jacobian_error": self.jacobian.as_ref().err().map(ToString::to_string),
            "det_closed_form": finite_or_null(self.det_closed),
            "det_closed_form_exact": self.zero_virtual_skew,
            "det_numeric": self.det_numeric().map(finite_or_null),
            "cond": self.cond.map(finite_or_null),
            "finite_difference": self.fd_max_abs.map(|d| json!({
                "step": self.fd_step,
                "max_abs_diff": d,
            })),
        })
    }

    fn write_human(&self, out: &mut dyn Write) -> std::io::Result<()> {
        let v = |p: &Vec3| format!("({:.10}, {:.10}, {:.10})", p.x, p.y, p.z);
        let frame = match self.frame {
            Frame::Zero => "frame 0",
            Frame::World => "W",
        };
        writeln!(out, "rig          {} ({})", self.rig_name, self.rig_source)?;
        writeln!(out, "point        p = {} m in {frame}", v(&self.point))?;
        if self.frame == Frame::World {
            writeln!(out, "             p_0 = {} m in frame 0", v(&self.p0))?;
        }
        match &self.validity {
            Ok(_) => writeln!(out, "valid        yes")?,
            Err(e) => writeln!(out, "valid        NO: {e}")?,
        }
        writeln!(out, "depths       Z = {:.10} m (left)", self.z)?;
        writeln!(out, "             D = {:.10} m (virtual)", self.d)?;
        writeln!(out, "             Z_r = {:.10} m (right)", self.z_right)?;
        match &self.features {
            Ok(x) => writeln!(
                out,
                "X_s          (u_l, v_l, u_rv) = ({:.7}, {:.7}, {:.7}) px",
                x.x, x.y, x.z
            )?,
            Err(e) => writeln!(out, "X_s          not defined: {e}")?,
        }
        match &self.jacobian {
            Ok(j) => {
                writeln!(
                    out,
                    "J_X          px/m; rows u_l, v_l, u_rv; columns d/dx, d/dy, d/dz in {frame}"
                )?;
                for i in 0..3 {
                    writeln!(
                        out,
                        "             [{:>15.7} {:>15.7} {:>15.7} ]",
                        j[(i, 0)],
                        j[(i, 1)],
                        j[(i, 2)]
                    )?;
                }
            }
            Err(e) => writeln!(out, "J_X          not defined: {e}")?,
        }
        let exact = if self.zero_virtual_skew {
            ""
        } else {
            " (approximate: non-zero virtual skew)"
        };
        write!(
            out,
            "det J_X      closed form {:.9e} px^3/m^3{exact}",
            self.det_closed
        )?;
        match self.det_numeric() {
            Some(d) => writeln!(out, ", numeric {d:.9e} px^3/m^3")?,
            None => writeln!(out)?,
        }
        match self.cond {
            Some(c) => writeln!(
                out,
                "cond J_X     {c:.6}{} (near-singular above {:e}, refused above {:e})",
                if self.near_singular() {
                    "  NEAR-SINGULAR"
                } else {
                    ""
                },
                self.warn_cond,
                self.max_cond
            )?,
            None => writeln!(out, "cond J_X     not defined")?,
        }
        match self.fd_max_abs {
            Some(d) => writeln!(
                out,
                "FD check     max |J_X - J_FD| = {d:.3e} px/m (central differences, h = {:e} m)",
                self.fd_step
            )?,
            None => writeln!(out, "FD check     not available")?,
        }
        Ok(())
    }
}
