//! Rotations: elementary rotations, the skew map, SO(3) exp/log (docs/method.md §1) and ZYZ Euler
//! angles with their rate matrices (docs/method.md §1, §4.3; paper eq 14).
//!
//! All rotations are plain [`Mat3`]s acting on column vectors; angles are in rad.

use crate::error::{Error, Result, finite};
use crate::{Mat3, Vec3};

/// Skew-symmetric matrix `S(w)` with `S(w) r = w x r` (docs/method.md §1).
pub fn skew(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Inverse of [`skew`]: the vector of the skew-symmetric part of `m`, `(m32-m23, m13-m31, m21-m12)/2`.
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(m.m32 - m.m23, m.m13 - m.m31, m.m21 - m.m12) * 0.5
}

/// Rotation about x by `a` rad.
pub fn rx(a: f64) -> Mat3 {
    let (s, c) = libm::sincos(a);
    Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a` rad: `[[c,0,s],[0,1,0],[-s,0,c]]` (docs/method.md §1).
pub fn ry(a: f64) -> Mat3 {
    let (s, c) = libm::sincos(a);
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a` rad.
pub fn rz(a: f64) -> Mat3 {
    let (s, c) = libm::sincos(a);
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// SO(3) exponential `exp(S(w))` by Rodrigues' formula; below 1e-8 rad the second-order series is
/// used (docs/method.md §1). `w` is a rotation vector in rad.
pub fn exp(w: &Vec3) -> Mat3 {
    let th2 = w.norm_squared();
    let th = libm::sqrt(th2);
    let k = skew(w);
    let (a, b) = if th < 1e-8 {
        (1.0 - th2 / 6.0, 0.5 - th2 / 24.0)
    } else {
        (libm::sin(th) / th, (1.0 - libm::cos(th)) / th2)
    };
    Mat3::identity() + k * a + k * k * b
}

/// SO(3) logarithm `log(R)^vee`, a rotation vector in rad with norm in `[0, pi]`, including the
/// branch near pi (docs/method.md §1). Returns [`Error::NonFinite`] for a non-finite input.
///
/// `r` is assumed to be a rotation; it is not re-orthonormalised.
pub fn log(r: &Mat3) -> Result<Vec3> {
    let finite = [
        r.m11, r.m12, r.m13, r.m21, r.m22, r.m23, r.m31, r.m32, r.m33,
    ]
    .iter()
    .fold(0.0, |s, x| s + x * 0.0);
    // x * 0 is 0 for a finite x and NaN for an infinite or NaN one
    if finite != 0.0 {
        return Err(Error::NonFinite);
    }
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let v = Vec3::new(r.m32 - r.m23, r.m13 - r.m31, r.m21 - r.m12);
    // th = acos(c) as in docs/method.md §1, evaluated as atan2(sin, cos) with sin th = |v|/2: the same
    // value for a rotation, but accurate to 1e-16 near pi where acos loses half the digits.
    let th = libm::atan2(0.5 * v.norm(), c);
    if c < -0.999 {
        let b = ((r + r.transpose()) * 0.5 - Mat3::identity() * c) / (1.0 - c);
        let d = b.diagonal();
        let k = d.imax();
        let bkk = d.get(k).copied().unwrap_or(0.0);
        let row = Vec3::new(
            b.get((k, 0)).copied().unwrap_or(0.0),
            b.get((k, 1)).copied().unwrap_or(0.0),
            b.get((k, 2)).copied().unwrap_or(0.0),
        );
        if bkk <= 0.0 {
            return Err(Error::DegenerateFrame);
        }
        let mut a = row / libm::sqrt(bkk);
        if a.dot(&v) < 0.0 {
            a = -a;
        }
        return Ok(a * th);
    }
    let s = 0.5 * v.norm(); // = sin th for a rotation, th in [0, pi]
    Ok(if s > 1e-6 {
        v * (th / (2.0 * s))
    } else {
        v * (0.5 + th * th / 12.0)
    })
}

/// Rotation angle of `r` in rad, in `[0, pi]` (the orientation-error metric of docs/method.md §9).
pub fn angle(r: &Mat3) -> f64 {
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    libm::atan2(vee(r).norm(), c)
}

/// Re-orthonormalises a near-rotation by Gram-Schmidt on its columns (used after integration).
pub fn orthonormalize(r: &Mat3) -> Mat3 {
    let x = r.column(0).normalize();
    let y0 = r.column(1) - x * x.dot(&r.column(1));
    let y = y0.normalize();
    let z = x.cross(&y);
    Mat3::from_columns(&[x, y, z])
}

/// Checks that `r` is a proper rotation within `tol` (`|R^T R - I|_max <= tol`, `det R > 0`).
pub fn check_rotation(r: &Mat3, tol: f64) -> Result<()> {
    finite(r)?;
    let e = (r.transpose() * r - Mat3::identity()).abs().max();
    if e <= tol && r.determinant() > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter)
    }
}

/// ZYZ Euler angles `a = (phi, theta, psi)` with `R = Rz(phi) Ry(theta) Rz(psi)`, `theta` in
/// `[0, pi]` (docs/method.md §1). At the singularity `sqrt(R13^2 + R23^2) < 1e-12`,
/// `phi = atan2(R21, R11)` and `psi = 0`.
pub fn zyz_from_rotation(r: &Mat3) -> Vec3 {
    let st = libm::sqrt(r.m13 * r.m13 + r.m23 * r.m23);
    let theta = libm::atan2(st, r.m33);
    if st < 1e-12 {
        Vec3::new(libm::atan2(r.m21, r.m11), theta, 0.0)
    } else {
        Vec3::new(libm::atan2(r.m23, r.m13), theta, libm::atan2(r.m32, -r.m31))
    }
}

/// Rotation `Rz(phi) Ry(theta) Rz(psi)` from ZYZ angles `a = (phi, theta, psi)` in rad.
pub fn rotation_from_zyz(a: &Vec3) -> Mat3 {
    rz(a.x) * ry(a.y) * rz(a.z)
}

/// The ZYZ rate matrix `T(a)` with `w = T(a) da/dt` (fixed-frame angular velocity, docs/method.md §4.3):
/// `[[0, -sin phi, cos phi sin theta], [0, cos phi, sin phi sin theta], [1, 0, cos theta]]`,
/// `det T = -sin theta`.
pub fn zyz_rate_matrix(a: &Vec3) -> Mat3 {
    let (sp, cp) = libm::sincos(a.x);
    let (st, ct) = libm::sincos(a.y);
    Mat3::new(0.0, -sp, cp * st, 0.0, cp, sp * st, 1.0, 0.0, ct)
}

/// The paper's printed `B(s)` (eq 14): [`zyz_rate_matrix`] with columns 1 and 3 swapped,
/// `[[cos phi sin theta, -sin phi, 0], [sin phi sin theta, cos phi, 0], [cos theta, 0, 1]]`
/// (docs/method.md §3 item 7). It is only correct for the angle order `(psi, theta, phi)`; kept for
/// reproducing the paper (`paper_printed_B`).
pub fn paper_printed_b(a: &Vec3) -> Mat3 {
    let (sp, cp) = libm::sincos(a.x);
    let (st, ct) = libm::sincos(a.y);
    Mat3::new(cp * st, -sp, 0.0, sp * st, cp, 0.0, ct, 0.0, 1.0)
}

/// Wraps an angle (rad) into `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let r = libm::fmod(a + core::f64::consts::PI, two_pi);
    (if r < 0.0 { r + two_pi } else { r }) - core::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_round_trip_including_pi_branch() {
        for &(x, y, z) in &[
            (0.1, -0.2, 0.3),
            (1e-10, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            (3.0, 0.5, -0.2),
            (0.0, 0.0, core::f64::consts::PI - 1e-4),
        ] {
            let w = Vec3::new(x, y, z);
            let r = exp(&w);
            check_rotation(&r, 1e-12).unwrap();
            let w2 = log(&r).unwrap();
            assert!((w - w2).norm() < 1e-7, "{w} vs {w2}");
        }
        // exactly pi about a tilted axis: log returns an axis of length pi, exp maps back.
        let axis = Vec3::new(1.0, 2.0, -2.0).normalize();
        let r = exp(&(axis * core::f64::consts::PI));
        let w = log(&r).unwrap();
        assert!((w.norm() - core::f64::consts::PI).abs() < 1e-9);
        assert!((exp(&w) - r).abs().max() < 1e-9);
        for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY] {
            for k in 0..9 {
                let mut m = exp(&Vec3::new(0.1, 0.2, 0.3));
                m[k] = bad;
                assert_eq!(log(&m), Err(Error::NonFinite));
            }
        }
    }

    #[test]
    fn zyz_round_trip_and_singular_branch() {
        let a = Vec3::new(0.4, 1.1, -2.0);
        let r = rotation_from_zyz(&a);
        assert!((zyz_from_rotation(&r) - a).norm() < 1e-12);
        let r0 = rotation_from_zyz(&Vec3::new(0.3, 0.0, 0.2));
        let a0 = zyz_from_rotation(&r0);
        assert!((a0 - Vec3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn rate_matrix_matches_differentiated_angles() {
        // w = T(a) da/dt: compare with w from R(a + h da) R(a - h da)^T.
        let a = Vec3::new(0.7, 0.9, -0.4);
        let da = Vec3::new(0.3, -0.2, 0.5);
        let h = 1e-6;
        let rp = rotation_from_zyz(&(a + da * h));
        let rm = rotation_from_zyz(&(a - da * h));
        let w_fd = vee(&((rp - rm) / (2.0 * h) * rotation_from_zyz(&a).transpose()));
        let w = zyz_rate_matrix(&a) * da;
        assert!((w - w_fd).norm() < 1e-8, "{w} vs {w_fd}");
        assert!((zyz_rate_matrix(&a).determinant() + libm::sin(a.y)).abs() < 1e-12);
        // the printed B is T with columns 1 and 3 swapped
        let t = zyz_rate_matrix(&a);
        let b = paper_printed_b(&a);
        assert_eq!(b.column(0), t.column(2));
        assert_eq!(b.column(2), t.column(0));
    }

    #[test]
    fn wrap_is_in_range() {
        for k in -20..20 {
            let a = k as f64 * 0.77;
            let w = wrap_angle(a);
            assert!((-core::f64::consts::PI..core::f64::consts::PI).contains(&w));
            assert!((libm::sin(w) - libm::sin(a)).abs() < 1e-12);
        }
    }
}
