//! Visual orientation (paper eqs 14-16; docs/method.md §4.2, §4.3): frames built from three marker
//! corners in composite-feature space (or, for the metric variants, in frame 0), ZYZ or log-map
//! orientation errors, and the stability diagnostic of the visual-space frames.

use crate::error::{Error, Result, finite};
use crate::marker::{SquareMarker, StereoObservation};
use crate::so3::{exp, log, paper_printed_b, wrap_angle, zyz_from_rotation, zyz_rate_matrix};
use crate::vcc::{MarkerFeatures, VccModel};
use crate::{Mat3, Vec3};

/// How the visual orientation `R_s` is built from the corners (docs/method.md §4.2 table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameKind {
    /// Eq (15) as printed: `[a, b, a x b]`, not a rotation (for Euler variants only).
    PaperPrintedRaw,
    /// Gram-Schmidt on `a`, `b` in composite-feature space.
    Gs,
    /// The nearest rotation (polar factor) to the raw matrix.
    Polar,
    /// Gram-Schmidt on `Y_j = J_X(p_o)^-1 (X_sj - X_s(o))` (metric to first order).
    Undist,
    /// Gram-Schmidt on the triangulated corners `p_1 - p_2`, `p_3 - p_2` (exact metric; default).
    #[default]
    Tri,
}

/// How the orientation error `e_w` (rad) is formed (docs/method.md §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorKind {
    /// `e_w = T(a_s) wrap(a_s - a_sd)` with the correct ZYZ rate matrix `T`.
    EulerT,
    /// As printed: `B(a_s) wrap(a_s - a_sd)` (eq 14; `B` is `T` with columns 1 and 3 swapped).
    PaperPrintedB,
    /// `e_w = log(R_s R_sd^T)^vee` (default).
    #[default]
    Log,
}

fn unit(a: &Vec3) -> Result<Vec3> {
    let n = a.norm();
    if !(n > 1e-12) {
        return Err(Error::DegenerateFrame);
    }
    Ok(a / n)
}

/// Gram-Schmidt frame: `c1 = n(a)`, `c2 = n(b - (b.c1) c1)`, `c3 = c1 x c2` (docs/method.md §4.2 `gs`).
/// [`Error::DegenerateFrame`] if `a` and `b` are (nearly) parallel or zero.
pub fn gram_schmidt(a: &Vec3, b: &Vec3) -> Result<Mat3> {
    finite(a)?;
    finite(b)?;
    let c1 = unit(a)?;
    let bn = unit(b)?;
    let r = bn - c1 * bn.dot(&c1);
    let rn = r.norm();
    if !(rn > 1e-9) {
        return Err(Error::DegenerateFrame);
    }
    let c2 = r / rn;
    Ok(Mat3::from_columns(&[c1, c2, c1.cross(&c2)]))
}

/// The raw eq (15) matrix `[n(a), n(b), n(a) x n(b)]`: its columns are not orthogonal and column 3
/// has norm `sin(angle(a, b))` (docs/method.md §3 item 8).
pub fn raw_frame(a: &Vec3, b: &Vec3) -> Result<Mat3> {
    finite(a)?;
    finite(b)?;
    let na = unit(a)?;
    let nb = unit(b)?;
    Ok(Mat3::from_columns(&[na, nb, na.cross(&nb)]))
}

/// Nearest rotation to `m` in the Frobenius norm: `U diag(1, 1, sign det(U V^T)) V^T`.
pub fn polar(m: &Mat3) -> Result<Mat3> {
    finite(m)?;
    let svd = m
        .try_svd(true, true, 1e-15, 500)
        .ok_or(Error::DegenerateFrame)?;
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Err(Error::DegenerateFrame),
    };
    let s = if (u * vt).determinant() < 0.0 {
        -1.0
    } else {
        1.0
    };
    Ok(u * Mat3::from_diagonal(&Vec3::new(1.0, 1.0, s)) * vt)
}

/// The corner differences `(dX_1, dX_3) = (X_s1 - X_s2, X_s3 - X_s2)` (px).
fn differences(f: &MarkerFeatures) -> (Vec3, Vec3) {
    let [x1, x2, x3, _] = f.corners;
    (x1 - x2, x3 - x2)
}

/// The visual orientation `R_s` of a marker (docs/method.md §4.2). `a = n(dX_1)` and
/// `b = ysign n(dX_3)`; `ysign = -1` reproduces eq (15)'s `-y`. For [`FrameKind::Undist`] and
/// [`FrameKind::Tri`] the differences are first mapped to metric space (m) by the model.
pub fn visual_frame(
    model: &VccModel,
    f: &MarkerFeatures,
    kind: FrameKind,
    ysign: f64,
) -> Result<Mat3> {
    let (d1, d3) = match kind {
        FrameKind::PaperPrintedRaw | FrameKind::Gs | FrameKind::Polar => differences(f),
        FrameKind::Undist => {
            let p_o = model.triangulate(&f.centre)?;
            let lu = crate::linalg::Lu::<3>::new(&model.jacobian(&p_o)?)?;
            let [x1, x2, x3, _] = f.corners;
            let y = |x: Vec3| lu.solve(&(x - f.centre));
            let y2 = y(x2);
            (y(x1) - y2, y(x3) - y2)
        }
        FrameKind::Tri => {
            let [x1, x2, x3, _] = f.corners;
            let p = [
                model.triangulate(&x1)?,
                model.triangulate(&x2)?,
                model.triangulate(&x3)?,
            ];
            return metric_frame(&p, ysign);
        }
    };
    let b = d3 * ysign;
    match kind {
        FrameKind::PaperPrintedRaw => raw_frame(&d1, &b),
        FrameKind::Polar => polar(&raw_frame(&d1, &b)?),
        _ => gram_schmidt(&d1, &b),
    }
}

/// The triangulated (`tri`) frame from metric corner positions `p_1, p_2, p_3` (m, frame 0):
/// Gram-Schmidt on `p_1 - p_2` and `ysign (p_3 - p_2)` (docs/method.md §4.2).
pub fn metric_frame(p: &[Vec3; 3], ysign: f64) -> Result<Mat3> {
    let [p1, p2, p3] = p;
    gram_schmidt(&(p1 - p2), &((p3 - p2) * ysign))
}

/// [`metric_frame`] of `p`, then [`orientation_error`] ([`ErrorKind::Log`]) against `r_sd` and
/// [`zyz_sin_theta`] of the frame, fused into scalar code: `(e_w, sin theta_s)` (rad, -). The
/// same values and the same first error as the three functions in turn
/// (`tests::tri_log_error_matches_the_composition`): the Gram-Schmidt frame is not stored as a
/// matrix and `R_s R_sd^T` is formed directly (`r_sd_t` is `R_sd^T`, given by the caller so it
/// is transposed once per goal).
pub fn tri_log_error(p: &[Vec3; 3], ysign: f64, r_sd_t: &Mat3) -> Result<(Vec3, f64)> {
    let [p1, p2, p3] = p;
    let a = [p1.x - p2.x, p1.y - p2.y, p1.z - p2.z];
    let b = [
        (p3.x - p2.x) * ysign,
        (p3.y - p2.y) * ysign,
        (p3.z - p2.z) * ysign,
    ];
    if !a.iter().chain(b.iter()).all(|x| x.is_finite()) {
        return Err(Error::NonFinite);
    }
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let na = libm::sqrt(dot(&a, &a));
    if !(na > 1e-12) {
        return Err(Error::DegenerateFrame);
    }
    let c1 = [a[0] / na, a[1] / na, a[2] / na];
    let nb = libm::sqrt(dot(&b, &b));
    if !(nb > 1e-12) {
        return Err(Error::DegenerateFrame);
    }
    let bn = [b[0] / nb, b[1] / nb, b[2] / nb];
    let k = dot(&bn, &c1);
    let r = [bn[0] - c1[0] * k, bn[1] - c1[1] * k, bn[2] - c1[2] * k];
    let rn = libm::sqrt(dot(&r, &r));
    if !(rn > 1e-9) {
        return Err(Error::DegenerateFrame);
    }
    let c2 = [r[0] / rn, r[1] / rn, r[2] / rn];
    let c3 = [
        c1[1] * c2[2] - c1[2] * c2[1],
        c1[2] * c2[0] - c1[0] * c2[2],
        c1[0] * c2[1] - c1[1] * c2[0],
    ];
    // R_s = [c1 c2 c3] (columns); row i of R_s is (c1[i], c2[i], c3[i]). `orientation_error`'s
    // finiteness check of R_s is left out: from finite `a`, `b` the unit vectors c1, c2 (divided
    // by norms above 1e-12 and 1e-9) and c3 are finite. That of `R_sd` is left to `log`: a
    // non-finite `R_sd` makes `R_s R_sd^T` non-finite, which `log` reports as the same
    // `NonFinite` (tested).
    let t = r_sd_t;
    // m = R_s R_sd^T, each entry summed over k in nalgebra's order
    let m = |i: usize, col: [f64; 3]| {
        let row = [
            c1.get(i).copied().unwrap_or(0.0),
            c2.get(i).copied().unwrap_or(0.0),
            c3.get(i).copied().unwrap_or(0.0),
        ];
        dot(&row, &col)
    };
    let (t1, t2, t3) = (
        [t.m11, t.m21, t.m31],
        [t.m12, t.m22, t.m32],
        [t.m13, t.m23, t.m33],
    );
    let mm = Mat3::new(
        m(0, t1),
        m(0, t2),
        m(0, t3),
        m(1, t1),
        m(1, t2),
        m(1, t3),
        m(2, t1),
        m(2, t2),
        m(2, t3),
    );
    let sin_theta = libm::sqrt(c3[0] * c3[0] + c3[1] * c3[1]).min(1.0);
    Ok((log(&mm)?, sin_theta))
}

/// The visual frame of a checked marker: for [`FrameKind::Tri`] from its already triangulated
/// corners, otherwise [`visual_frame`].
pub fn checked_frame(
    model: &VccModel,
    f: &MarkerFeatures,
    m: &crate::vcc::CheckedMarker,
    kind: FrameKind,
    ysign: f64,
) -> Result<Mat3> {
    match kind {
        FrameKind::Tri => {
            let [p1, p2, p3, _] = m.corners;
            metric_frame(&[p1, p2, p3], ysign)
        }
        kind => visual_frame(model, f, kind, ysign),
    }
}

/// The orientation error `e_w` (rad, frame-0 axes for the log map) between the current visual
/// frame `r_s` and the desired `r_sd` (docs/method.md §4.3).
pub fn orientation_error(kind: ErrorKind, r_s: &Mat3, r_sd: &Mat3) -> Result<Vec3> {
    finite(r_s)?;
    finite(r_sd)?;
    match kind {
        ErrorKind::Log => log(&(r_s * r_sd.transpose())),
        ErrorKind::EulerT | ErrorKind::PaperPrintedB => {
            let a = zyz_from_rotation(r_s);
            let ad = zyz_from_rotation(r_sd);
            let da = a - ad;
            let da = Vec3::new(wrap_angle(da.x), wrap_angle(da.y), wrap_angle(da.z));
            let m = if kind == ErrorKind::EulerT {
                zyz_rate_matrix(&a)
            } else {
                paper_printed_b(&a)
            };
            Ok(m * da)
        }
    }
}

/// `sin theta_s` of the ZYZ angles of a visual frame: near 0 the Euler errors are ill-defined
/// (docs/method.md §4.3; the paper's start pose is on this singularity).
pub fn zyz_sin_theta(r_s: &Mat3) -> f64 {
    // sin(atan2(st, r33)) with st = sqrt(r13^2 + r23^2) >= 0 and st^2 + r33^2 = 1 (a unit column)
    libm::sqrt(r_s.m13 * r_s.m13 + r_s.m23 * r_s.m23).min(1.0)
}

/// Angle (rad) between the visual x and y axes `dX_1` and `dX_3` in composite-feature space: 90 deg
/// for a conformal rig, far from it on ordinary rigs (docs/method.md §4.2 diagnostic).
pub fn visual_axis_angle(f: &MarkerFeatures) -> f64 {
    let (d1, d3) = differences(f);
    let c = d1.dot(&d3) / (d1.norm() * d3.norm());
    libm::acos(c.clamp(-1.0, 1.0))
}

/// The orientation stability matrix `G = de/dw_0` of docs/method.md §4.2 at the pose `(p, R_0o)` with
/// desired frame `r_sd`: central differences (step 1e-6 rad) of `e = log(R_s R_sd^T)` under a
/// spatial rotation `R_0o <- exp(S(h e_k)) R_0o`, the marker seen through the model's own rig.
/// The goal attracts the loop `w = -lambda J_w^-1 e` only if every eigenvalue of `G J_w^-1` has a
/// positive real part (see [`stability_eigenvalues`]).
pub fn orientation_gain_matrix(
    model: &VccModel,
    marker: &SquareMarker,
    p: &Vec3,
    r_0o: &Mat3,
    kind: FrameKind,
    ysign: f64,
    r_sd: &Mat3,
) -> Result<Mat3> {
    let h = 1e-6;
    let e_at = |w: Vec3| -> Result<Vec3> {
        let r = exp(&w) * r_0o;
        let obs = StereoObservation::project(model.rig(), marker, p, &r)?;
        let f = model.marker_features(&obs)?;
        let rs = visual_frame(model, &f, kind, ysign)?;
        log(&(rs * r_sd.transpose()))
    };
    let mut g = Mat3::zeros();
    for k in 0..3 {
        let mut d = Vec3::zeros();
        if let Some(x) = d.get_mut(k) {
            *x = h;
        }
        g.set_column(k, &((e_at(d)? - e_at(-d)?) / (2.0 * h)));
    }
    Ok(g)
}

/// Eigenvalues (real, imaginary parts) of a real 3x3 matrix, e.g. `G J_w^-1`; computed from the
/// characteristic cubic. The loop is locally stable iff all real parts are positive.
pub fn stability_eigenvalues(m: &Mat3) -> Result<[(f64, f64); 3]> {
    finite(m)?;
    // characteristic polynomial  l^3 - c2 l^2 + c1 l - c0
    let c2 = m.trace();
    let c1 = m.m11 * m.m22 - m.m12 * m.m21 + m.m11 * m.m33 - m.m13 * m.m31 + m.m22 * m.m33
        - m.m23 * m.m32;
    let c0 = m.determinant();
    // depressed cubic t^3 + p t + q with l = t + c2/3
    let a = -c2;
    let b = c1;
    let c = -c0;
    let p = b - a * a / 3.0;
    let q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c;
    let shift = -a / 3.0;
    let disc = q * q / 4.0 + p * p * p / 27.0;
    if disc > 0.0 {
        let sd = libm::sqrt(disc);
        let u = libm::cbrt(-q / 2.0 + sd);
        let v = libm::cbrt(-q / 2.0 - sd);
        let re = -(u + v) / 2.0 + shift;
        let im = (u - v) * libm::sqrt(3.0) / 2.0;
        Ok([(u + v + shift, 0.0), (re, im), (re, -im)])
    } else {
        // three real roots (trigonometric form)
        let r = libm::sqrt((-p / 3.0).max(0.0));
        let arg = if r > 0.0 {
            (-q / (2.0 * r * r * r)).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let phi = libm::acos(arg) / 3.0;
        let tp = 2.0 * core::f64::consts::PI / 3.0;
        Ok([
            (2.0 * r * libm::cos(phi) + shift, 0.0),
            (2.0 * r * libm::cos(phi - tp) + shift, 0.0),
            (2.0 * r * libm::cos(phi + tp) + shift, 0.0),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::so3::{rotation_from_zyz, rz};

    #[test]
    fn tri_log_error_matches_the_composition() {
        let mut seed = 0x1234_5678_9abc_def1u64;
        let mut r = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (mut ok, mut err, mut near_pi) = (0, 0, 0);
        for k in 0..20000 {
            let v = |r: &mut dyn FnMut() -> f64| Vec3::new(r(), r(), r());
            let mut p = [v(&mut r), v(&mut r), v(&mut r)];
            let r_sd = exp(&(v(&mut r) * 1.8));
            match k % 8 {
                // R_s R_sd^T near pi: the other branch of the log
                1 => {
                    let r_s = exp(&(v(&mut r).normalize()
                        * (core::f64::consts::PI - 0.002 - 0.05 * r().abs())))
                        * r_sd;
                    p = [p[1] + r_s.column(0) * 0.3, p[1], p[1] - r_s.column(1) * 0.2];
                }
                2 => p[2] = p[1] + (p[0] - p[1]) * r(),
                3 => p[0] = p[1],
                4 => p[2].y = [f64::NAN, f64::INFINITY, 1e300][k % 3],
                5 => p[0] *= 1e-13,
                _ => {}
            }
            let ysign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let mut r_sd = r_sd;
            if k % 97 == 6 {
                r_sd[(k % 3, 1)] = [f64::NAN, f64::INFINITY, -f64::INFINITY][k % 3];
            }
            let want = metric_frame(&p, ysign).and_then(|rs| {
                Ok((
                    orientation_error(ErrorKind::Log, &rs, &r_sd)?,
                    zyz_sin_theta(&rs),
                ))
            });
            let got = tri_log_error(&p, ysign, &r_sd.transpose());
            match (got, want) {
                (Ok((e, s)), Ok((e0, s0))) => {
                    assert_eq!(e.map(f64::to_bits), e0.map(f64::to_bits));
                    assert_eq!(s.to_bits(), s0.to_bits());
                    ok += 1;
                    near_pi += usize::from(e.norm() > 3.0);
                }
                (Err(a), Err(b)) => {
                    assert_eq!(a, b);
                    err += 1;
                }
                (a, b) => panic!("{p:?}: {a:?} vs {b:?}"),
            }
        }
        assert!(
            ok > 10000 && err > 3000 && near_pi > 1000,
            "{ok} {err} {near_pi}"
        );
    }

    #[test]
    fn gram_schmidt_is_a_rotation_keeping_column_one() {
        let a = Vec3::new(1.0, 0.2, -0.1);
        let b = Vec3::new(0.3, 1.0, 0.4);
        let r = gram_schmidt(&a, &b).unwrap();
        crate::so3::check_rotation(&r, 1e-12).unwrap();
        assert!((r.column(0) - a.normalize()).norm() < 1e-12);
        assert_eq!(gram_schmidt(&a, &(a * 2.0)), Err(Error::DegenerateFrame));
    }

    #[test]
    fn raw_frame_is_not_a_rotation_and_polar_is() {
        let a = Vec3::new(1.0, 0.0, 0.0);
        let b = Vec3::new(1.0, 1.0, 0.0);
        let raw = raw_frame(&a, &b).unwrap();
        assert!((raw.column(2).norm() - libm::sin(core::f64::consts::FRAC_PI_4)).abs() < 1e-12);
        let p = polar(&raw).unwrap();
        crate::so3::check_rotation(&p, 1e-10).unwrap();
    }

    #[test]
    fn log_error_is_the_relative_rotation() {
        let rd = rotation_from_zyz(&Vec3::new(0.3, 1.0, -0.5));
        let w = Vec3::new(0.1, -0.2, 0.05);
        let r = exp(&w) * rd;
        let e = orientation_error(ErrorKind::Log, &r, &rd).unwrap();
        assert!((e - w).norm() < 1e-12);
    }

    #[test]
    fn euler_t_error_is_first_order_the_rotation_vector() {
        let rd = rotation_from_zyz(&Vec3::new(0.3, 1.0, -0.5));
        let w = Vec3::new(1e-5, -2e-5, 0.5e-5);
        let r = exp(&w) * rd;
        let e = orientation_error(ErrorKind::EulerT, &r, &rd).unwrap();
        assert!((e - w).norm() < 1e-9, "{e} vs {w}");
        // the printed B is not: it mixes the axes
        let eb = orientation_error(ErrorKind::PaperPrintedB, &r, &rd).unwrap();
        assert!((eb - w).norm() > 1e-6);
    }

    #[test]
    fn eigenvalues_of_known_matrices() {
        let d = Mat3::from_diagonal(&Vec3::new(1.0, 2.0, 3.0));
        let mut re: [f64; 3] = stability_eigenvalues(&d).unwrap().map(|e| e.0);
        re.sort_by(f64::total_cmp);
        assert!(
            (re[0] - 1.0).abs() < 1e-9 && (re[1] - 2.0).abs() < 1e-9 && (re[2] - 3.0).abs() < 1e-9
        );
        // rotation by 90 deg about z scaled: eigenvalues 2, +-2i
        let m = rz(core::f64::consts::FRAC_PI_2) * 2.0;
        let ev = stability_eigenvalues(&m).unwrap();
        let mut ims: [f64; 3] = ev.map(|e| e.1.abs());
        ims.sort_by(f64::total_cmp);
        assert!((ims[2] - 2.0).abs() < 1e-9);
    }
}
