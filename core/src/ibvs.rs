//! The classical stereo IBVS baseline (paper Sec IV-A.1, eq 1; docs/method.md §5).
//!
//! The four marker corners are point features in both real images. Each corner `p_i` (m, frame 0)
//! seen by camera `c` contributes two pixel rows `(u, v)` (px) whose Jacobian with respect to the
//! **object twist** `u = [v; w]` (frame 0, `v` the velocity of the reference point o in m/s, `w`
//! the spatial angular velocity in rad/s, `dp_i/dt = v + w x (p_i - o)`, docs/method.md §1) is
//! [`object_rows`]. Stacking `(u_l, v_l, u_r, v_r)` per corner gives the `4N x 6` matrix `L`
//! ([`stack`]; 16x6 for the square marker) and the feature vector `s` ([`feature_vector`]) in the
//! same order. The control law `u = -lambda pinv(L_hat) (s - s_d)` uses [`lhat`] and
//! [`pinv_solve`] (SVD, `cond = s_max / s_min`); [`dls_solve`] is a damped alternative.
//!
//! The point-feature interaction matrix is [`interaction_matrix`], the corrected eq (1); the
//! paper's printed eq (1) has three wrong entries (docs/method.md §3 item 5) and is kept, for
//! investigation only, as [`interaction_matrix_paper_printed`].
//!
//! Nothing here allocates or panics: every fallible function returns [`Error`].

use crate::camera::{Camera, PROJECTION_MIN_DEPTH, StereoRig};
use crate::error::{Error, Result, finite};
use crate::linalg::Lu;
use crate::so3::skew;
use crate::{Mat6, Vec2, Vec3, Vec6};
use nalgebra::{Const, DimMin, Matrix2, SMatrix, SVector};

/// Convergence tolerance of the one-sided Jacobi SVD in [`pinv_svd`] (dimensionless): it stops
/// when every pair of columns `a_p, a_q` of `L V` has `|a_p . a_q| <= SVD_TOL ||a_p|| ||a_q||`.
pub const SVD_TOL: f64 = 1e-15;
/// Sweep budget of the one-sided Jacobi SVD in [`pinv_svd`] (one sweep rotates each of the 15
/// column pairs once; it converges quadratically, in 5 to 10 sweeps for the classical law's `L`).
pub const SVD_MAX_SWEEPS: usize = 40;

/// Point-feature interaction matrix (paper Sec IV-A.1, eq 1, **corrected**; docs/method.md §5).
///
/// `x = X/Z`, `y = Y/Z` are the normalised image coordinates (dimensionless) and `z = Z` the
/// depth (m, > 0) of a point `P = (X, Y, Z)` in the camera frame. The camera is fixed and the point
/// moves with `dP/dt = v_c + w_c x P`, i.e. the twist `[v_c; w_c]` (m/s, rad/s) is that of the
/// **object**, taken at the camera origin and expressed in camera coordinates. Then
/// `d(x, y)/dt = L [v_c; w_c]` with
/// ```text
/// L = [[1/Z, 0, -x/Z, -x y, 1 + x^2, -y], [0, 1/Z, -y/Z, -(1 + y^2), x y, x]]
/// ```
/// This is minus ViSP's matrix, which is written for the camera's own twist. Rows are in
/// normalised units per (m/s, rad/s); multiply by `K[:2,:2]` for px.
///
/// The paper's printed eq (1) differs in three entries (docs/method.md §3 item 5); see
/// [`interaction_matrix_paper_printed`]. The caller must ensure `z > 0` (no check here: with
/// `z = 0` the translational entries are infinite); [`object_rows`] performs the checks.
pub fn interaction_matrix(x: f64, y: f64, z: f64) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / z;
    SMatrix::<f64, 2, 6>::new(
        iz,
        0.0,
        -x * iz,
        -x * y,
        1.0 + x * x,
        -y,
        0.0,
        iz,
        -y * iz,
        -(1.0 + y * y),
        x * y,
        x,
    )
}

/// **For investigation only, never the default:** the interaction matrix exactly as printed in
/// the paper (Sec IV-A.1, eq 1), with its three wrong entries (docs/method.md §3 item 5):
/// ```text
/// L_printed = [[1/Z, 0, -x/Z, -x y, 1 + x^2, -x], [0, 1/Z, -y/Z, 1 + y^2, x y, y]]
/// ```
/// Entry (1,6) is printed `-x` (correct `-y`), (2,4) `+(1 + y^2)` (correct `-(1 + y^2)`) and
/// (2,6) `y` (correct `x`). The printed row 2 uses `z_0`, read here as the same per-camera point
/// depth `Z` (docs/method.md §3 item 3). Units and frames as in [`interaction_matrix`]; it is not the
/// Jacobian of any projection, so it exists only to reproduce the paper's Fig. 3 behaviour.
pub fn interaction_matrix_paper_printed(x: f64, y: f64, z: f64) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / z;
    SMatrix::<f64, 2, 6>::new(
        iz,
        0.0,
        -x * iz,
        -x * y,
        1.0 + x * x,
        -x,
        0.0,
        iz,
        -y * iz,
        1.0 + y * y,
        x * y,
        y,
    )
}

/// The two pixel rows `(u, v)` (px) of corner `p_i` in camera `cam` with respect to the object
/// twist `[v; w]` (frame 0; `v` in m/s is the velocity of the reference point `o`, `w` in rad/s
/// is spatial), paper Sec IV-A.1, eq 1 (corrected), docs/method.md §5:
/// ```text
/// L_i^c = K_c[:2,:2] (1/Z) [[1,0,-x],[0,1,-y]] R_c0 [I, -S(p_i - o)]
///       = K_c[:2,:2] L(x, y, Z) [[R_c0, S(o_c) R_c0], [0, R_c0]],   o_c = R_c0 (o - c_c)
/// ```
/// with `(x, y, Z)` from `R_c0 (p_i - c_c)` (the triangulated point, docs/method.md §5 "Geometry").
/// `p_i` and `o` are in m, frame 0. Units: px/m in columns 1-3, px/rad in columns 4-6.
///
/// Errors: [`Error::NonFinite`] for non-finite inputs or results, [`Error::BehindCamera`] (with
/// `camera: 0`; use [`object_rows_labelled`] to label it) if `Z <= 1e-9` m
/// ([`PROJECTION_MIN_DEPTH`]). Larger validity margins are the caller's policy.
pub fn object_rows(cam: &Camera, p_i: &Vec3, o: &Vec3) -> Result<SMatrix<f64, 2, 6>> {
    object_rows_labelled(cam, p_i, o, 0)
}

/// [`object_rows`] with the camera id (0 left, 1 right) reported in [`Error::BehindCamera`]
/// (paper Sec IV-A.1, eq 1; docs/method.md §5). Units and frames as in [`object_rows`].
pub fn object_rows_labelled(
    cam: &Camera,
    p_i: &Vec3,
    o: &Vec3,
    camera_id: u8,
) -> Result<SMatrix<f64, 2, 6>> {
    finite(p_i)?;
    finite(o)?;
    let pc = cam.to_camera(p_i);
    finite(&pc)?;
    if !(pc.z > PROJECTION_MIN_DEPTH) {
        return Err(Error::BehindCamera {
            camera: camera_id,
            depth: pc.z,
        });
    }
    let iz = 1.0 / pc.z;
    let (x, y) = (pc.x * iz, pc.y * iz);
    let k = &cam.intrinsics;
    let k2 = Matrix2::new(k.fx, k.skew, 0.0, k.fy);
    // d(x, y)/dP_c for a camera-frame point P_c, then d P_c / d p = R_c0.
    let proj = SMatrix::<f64, 2, 3>::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
    let lin: SMatrix<f64, 2, 3> = k2 * proj * cam.r_c0;
    // dp_i/dt = v - S(p_i - o) w.
    let ang: SMatrix<f64, 2, 3> = -(lin * skew(&(p_i - o)));
    let rows = SMatrix::<f64, 2, 6>::from_fn(|r, c| {
        if c < 3 {
            lin.get((r, c)).copied().unwrap_or(f64::NAN)
        } else {
            ang.get((r, c - 3)).copied().unwrap_or(f64::NAN)
        }
    });
    finite(&rows)?;
    Ok(rows)
}

/// Copies the 2x6 block `src` into rows `row0, row0 + 1` of `dst` (panic-free; out-of-range
/// rows are skipped, which cannot happen when `R == 4 N`).
fn put_rows<const R: usize>(dst: &mut SMatrix<f64, R, 6>, row0: usize, src: &SMatrix<f64, 2, 6>) {
    for r in 0..2 {
        for c in 0..6 {
            if let (Some(d), Some(s)) = (dst.get_mut((row0 + r, c)), src.get((r, c))) {
                *d = *s;
            }
        }
    }
}

/// The stacked stereo interaction matrix `L` (px per (m/s, rad/s)) of `N` corners seen by both
/// cameras, for the object twist `[v; w]` (frame 0, `v` at `o`), paper Sec IV-A.1, eq 1,
/// docs/method.md §5. Rows are ordered `(u_l, v_l, u_r, v_r)` per corner, corner by corner: rows
/// `4i, 4i+1` are [`object_rows`] of the left camera and `4i+2, 4i+3` of the right camera for
/// corner `i` (16x6 for the square marker). `corners` and `o` are in m, frame 0 (normally from
/// [`triangulate_corners`]).
///
/// `R == 4 N` is enforced at compile time (a post-monomorphisation `const` assertion).
///
/// Errors: [`Error::NonFinite`]; [`Error::BehindCamera`] with `camera` 0 (left) or 1 (right) if a
/// corner's depth is `<= 1e-9` m.
pub fn stack<const N: usize, const R: usize>(
    rig: &StereoRig,
    corners: &[Vec3; N],
    o: &Vec3,
) -> Result<SMatrix<f64, R, 6>> {
    const { assert!(R == 4 * N, "ibvs::stack needs R == 4 * N rows") };
    finite(o)?;
    let mut l = SMatrix::<f64, R, 6>::zeros();
    for (i, p) in corners.iter().enumerate() {
        let left = object_rows_labelled(&rig.left, p, o, 0)?;
        let right = object_rows_labelled(&rig.right, p, o, 1)?;
        put_rows(&mut l, 4 * i, &left);
        put_rows(&mut l, 4 * i + 2, &right);
    }
    Ok(l)
}

/// The stereo feature vector `s` (px) in the order of [`stack`]: `(u_l, v_l, u_r, v_r)` per
/// corner (paper Sec IV-A.1; docs/method.md §5). `left` and `right` are the ideal (undistorted) corner
/// pixels of the left and right images. `R == 4 N` is enforced at compile time. Non-finite pixels
/// are copied through (they are rejected by [`pinv_solve`] and [`dls_solve`]).
pub fn feature_vector<const N: usize, const R: usize>(
    left: &[Vec2; N],
    right: &[Vec2; N],
) -> SVector<f64, R> {
    const { assert!(R == 4 * N, "ibvs::feature_vector needs R == 4 * N entries") };
    let mut s = SVector::<f64, R>::zeros();
    for (i, (l, r)) in left.iter().zip(right.iter()).enumerate() {
        for (k, val) in [l.x, l.y, r.x, r.y].into_iter().enumerate() {
            if let Some(d) = s.get_mut(4 * i + k) {
                *d = val;
            }
        }
    }
    s
}

/// Midpoint triangulation of each corner from its ideal (undistorted) pixels in the left and
/// right images (px), and the reference point `o` as the corners' mean (m, frame 0; docs/method.md §5
/// "Geometry", Sec IV-A.1). Each corner is the midpoint of the common perpendicular of the rays
/// `n(R_k0^T K_k^-1 x~_k)` from the camera centres `c_k` ([`StereoRig::triangulate_midpoint`]).
/// For the square marker the mean of the corners is its centre.
///
/// Errors: [`Error::NonFinite`], [`Error::ParallelRays`], and [`Error::InvalidParameter`] if
/// `N == 0`. No depth check is made here; [`stack`] checks depths.
pub fn triangulate_corners<const N: usize>(
    rig: &StereoRig,
    left_ideal: &[Vec2; N],
    right_ideal: &[Vec2; N],
) -> Result<([Vec3; N], Vec3)> {
    if N == 0 {
        return Err(Error::InvalidParameter);
    }
    let mut pts = [Vec3::zeros(); N];
    let mut sum = Vec3::zeros();
    for ((p, l), r) in pts
        .iter_mut()
        .zip(left_ideal.iter())
        .zip(right_ideal.iter())
    {
        *p = rig.triangulate_midpoint(l, r)?;
        sum += *p;
    }
    let o = sum / N as f64;
    finite(&o)?;
    Ok((pts, o))
}

/// The input checks shared by [`pinv_solve`] and [`dls_solve`]: finite `l` and `e`, and a finite,
/// non-negative `param` (the threshold or the damping).
fn check_solve_inputs<const R: usize>(
    l: &SMatrix<f64, R, 6>,
    e: &SVector<f64, R>,
    param: f64,
) -> Result<()> {
    finite(l)?;
    finite(e)?;
    if !param.is_finite() {
        return Err(Error::NonFinite);
    }
    if param < 0.0 {
        return Err(Error::InvalidParameter);
    }
    Ok(())
}

/// The thin SVD `L = U diag(s) V^T` of an `R x 6` matrix by one-sided (Hestenes) Jacobi rotations
/// (docs/method.md §5 "Control"), kept as `W = L V = U diag(s)` (columns mutually orthogonal) and
/// `V^T`.
///
/// nalgebra 0.35's `try_svd` is not used: with `eps = f64::EPSILON` (and its default
/// `5 f64::EPSILON`) it stops unconverged when the two largest singular values are within about
/// 0.2 %, and `U S V^T` rebuilt `L` with up to 6.5e-3 relative error (tripod rig,
/// `classical_current`, dt = 1 ms, steps 308-322); larger tolerances fix those matrices but leave
/// 1e-11 .. 1e-9 on others, and no single tolerance was reliable. One-sided Jacobi converges
/// quadratically, to high relative accuracy, and its stopping test is the orthogonality itself.
#[derive(Debug, Clone)]
pub struct PinvSvd<const R: usize> {
    /// `W = L V` (units of `L`): column `k` is `s_k u_k`.
    w: SMatrix<f64, R, 6>,
    /// Singular values of `L` (unordered, >= 0; units of `L`).
    pub s: Vec6,
    /// `V^T` (6x6, orthogonal; rows are the right singular vectors of `L`).
    pub v_t: Mat6,
}

impl<const R: usize> PinvSvd<R> {
    /// `diag(s)^+ U^T e` for `L = U diag(s) V^T`: component `k` is `(w_k . e) / s_k^2` for the
    /// retained `s_k > threshold` and 0 otherwise (units of `e` per unit of `L`).
    pub fn s_pinv_u_t_mul(&self, e: &SVector<f64, R>, threshold: f64) -> Vec6 {
        let wte: Vec6 = self.w.transpose() * e;
        Vec6::from_fn(|k, _| {
            let sk = self.s.get(k).copied().unwrap_or(0.0);
            if sk > threshold && sk > 0.0 {
                wte.get(k).copied().unwrap_or(0.0) / (sk * sk)
            } else {
                0.0
            }
        })
    }

    /// The `R x 6` left singular vectors `U = W diag(s)^-1` (orthonormal columns; a column for
    /// `s_k = 0` is zero). For tests and diagnostics, not used on the control path.
    pub fn u(&self) -> SMatrix<f64, R, 6> {
        let mut u = self.w;
        for (mut col, &sk) in u.column_iter_mut().zip(self.s.iter()) {
            if sk > 0.0 {
                col /= sk;
            }
        }
        u
    }
}

/// [`PinvSvd`] of a finite `R x 6` matrix `L` (`R >= 6`): [`jacobi_svd`].
///
/// Errors: as [`jacobi_svd`].
pub fn pinv_svd<const R: usize>(l: &SMatrix<f64, R, 6>) -> Result<PinvSvd<R>> {
    let (w, s, v) = jacobi_svd(l)?;
    Ok(PinvSvd {
        w,
        s,
        v_t: v.transpose(),
    })
}

/// One-sided (Hestenes) Jacobi SVD of a finite `R x C` matrix `A` (`R >= C`; docs/method.md §5):
/// returns `(W, s, V)` with `W = A V` (columns mutually orthogonal, `w_k = s_k u_k`), the singular
/// values `s_k = |w_k|` (unordered, units of `A`) and `V` orthogonal (`C x C`).
///
/// `A` is scaled by `a = max |A_ij|`; then, sweep after sweep, every column pair `(p, q)` with
/// `|a_p . a_q| > SVD_TOL ||a_p|| ||a_q||` is rotated by the Jacobi angle that makes it orthogonal
/// (`zeta = (|a_q|^2 - |a_p|^2) / (2 a_p . a_q)`, `t = sign(zeta) / (|zeta| + sqrt(1 + zeta^2))`,
/// `c = 1 / sqrt(1 + t^2)`, `s = c t`), the same rotation accumulating into `V`. `A = 0` gives
/// `W = 0`, `s = 0`, `V = I`.
///
/// Errors: [`Error::NonFinite`] for a non-finite `a` or result; [`Error::SvdNotConverged`] (with the
/// largest `|a_p . a_q| / (||a_p|| ||a_q||)` left) if [`SVD_MAX_SWEEPS`] sweeps do not converge.
#[allow(clippy::type_complexity)]
pub fn jacobi_svd<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
) -> Result<(SMatrix<f64, R, C>, SVector<f64, C>, SMatrix<f64, C, C>)> {
    finite(a)?;
    let scale = a.amax();
    if !(scale > 0.0) {
        return Ok((SMatrix::zeros(), SVector::zeros(), SMatrix::identity()));
    }
    let mut m: SMatrix<f64, R, C> = a / scale;
    let mut v = SMatrix::<f64, C, C>::identity();
    let mut worst = f64::INFINITY;
    for _ in 0..SVD_MAX_SWEEPS {
        worst = 0.0;
        for p in 0..C {
            for q in (p + 1)..C {
                let (alpha, beta, gamma) = {
                    let ap = m.column(p);
                    let aq = m.column(q);
                    (ap.norm_squared(), aq.norm_squared(), ap.dot(&aq))
                };
                let denom = libm::sqrt(alpha * beta);
                if !(denom > 0.0) || gamma == 0.0 {
                    continue;
                }
                let off = gamma.abs() / denom;
                if off > worst {
                    worst = off;
                }
                if off <= SVD_TOL {
                    continue;
                }
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + libm::sqrt(1.0 + zeta * zeta));
                let c = 1.0 / libm::sqrt(1.0 + t * t);
                let sn = c * t;
                rotate_columns(&mut m, p, q, c, sn);
                rotate_columns(&mut v, p, q, c, sn);
            }
        }
        if worst <= SVD_TOL {
            break;
        }
    }
    if !(worst <= SVD_TOL) {
        return Err(Error::SvdNotConverged { residual: worst });
    }
    let s = SVector::<f64, C>::from_fn(|k, _| m.column(k).norm() * scale);
    let w = m * scale;
    finite(&s)?;
    finite(&w)?;
    Ok((w, s, v))
}

/// Columns `p, q` of `m` replaced by `c m_p - s m_q` and `s m_p + c m_q` (a plane rotation).
fn rotate_columns<const R: usize, const C: usize>(
    m: &mut SMatrix<f64, R, C>,
    p: usize,
    q: usize,
    c: f64,
    s: f64,
) {
    for mut row in m.row_iter_mut() {
        let (Some(&xp), Some(&xq)) = (row.get(p), row.get(q)) else {
            continue;
        };
        if let Some(x) = row.get_mut(p) {
            *x = c * xp - s * xq;
        }
        if let Some(x) = row.get_mut(q) {
            *x = s * xp + c * xq;
        }
    }
}

/// Least-squares solution `x = pinv(L) e` by SVD, and the 2-norm condition number
/// `cond = s_max / s_min` of `L` (docs/method.md §5 "Control", Sec IV-A.1; docs/method.md §3 item 6).
///
/// `L` is `R x 6` (px per (m/s, rad/s) for [`stack`]), `e` is `R x 1` (px, e.g. `s - s_d`), and
/// `x` is a twist `[v; w]` (m/s, rad/s per unit of `e`); the control law is
/// `u = -lambda pinv_solve(L_hat, s - s_d)`. With `L = U diag(s) V^T`,
/// `x = sum_k [s_k > rel_threshold * s_max] (u_k . e / s_k) v_k`: singular values at or below
/// `rel_threshold * s_max` (and exact zeros, even with `rel_threshold = 0`) are treated as zero.
/// `cond` uses all six singular values, whatever the threshold, and is `f64::INFINITY` if
/// `s_min = 0` (including `L = 0`, for which `x = 0`). Needs `R >= 6` (the `where` bound). Refusing
/// an ill-conditioned `L` is the caller's policy (docs/method.md §9 flags `cond > 1e3`).
///
/// The SVD is [`pinv_svd`] (one-sided Jacobi, converged to orthogonality [`SVD_TOL`]).
///
/// Errors: [`Error::NonFinite`] for non-finite `l`, `e`, `rel_threshold` or results;
/// [`Error::InvalidParameter`] if `rel_threshold < 0`; [`Error::SvdNotConverged`] if the SVD does
/// not converge ([`pinv_svd`]).
pub fn pinv_solve<const R: usize>(
    l: &SMatrix<f64, R, 6>,
    e: &SVector<f64, R>,
    rel_threshold: f64,
) -> Result<(Vec6, f64)>
where
    Const<R>: DimMin<Const<6>, Output = Const<6>>,
{
    check_solve_inputs(l, e, rel_threshold)?;
    // pinv(L) e = V S^+ U^T e with S^+ U^T e = S^-2 W^T e (W = L V = U S): backward stable, the
    // error is about eps cond(L) (not eps cond(L)^2 as for V S^-2 V^T L^T e with an inexact V).
    let svd = pinv_svd(l)?;
    let s = svd.s;
    let s_max = s.max();
    let s_min = s.min();
    let cond = if s_min > 0.0 {
        s_max / s_min
    } else {
        f64::INFINITY
    };
    let y = svd.s_pinv_u_t_mul(e, rel_threshold * s_max);
    let x: Vec6 = svd.v_t.transpose() * y;
    finite(&x)?;
    Ok((x, cond))
}

/// Damped least squares `x = (L^T L + mu^2 I)^-1 L^T e` with `mu = damping` (docs/method.md §5
/// alternative to the pseudo-inverse, Sec IV-A.1), solved by 6x6 LU ([`Lu`]). Units as in
/// [`pinv_solve`]; `damping` has the units of `L`'s singular values (px per (m/s, rad/s) for
/// [`stack`]). As `damping -> 0` it tends to `pinv(L) e` for a full-rank `L`; `damping = 0` is the
/// plain normal equations.
///
/// Errors: [`Error::NonFinite`] for non-finite inputs or results; [`Error::InvalidParameter`] if
/// `damping < 0`; [`Error::Singular`] if `L^T L + mu^2 I` is numerically singular.
pub fn dls_solve<const R: usize>(
    l: &SMatrix<f64, R, 6>,
    e: &SVector<f64, R>,
    damping: f64,
) -> Result<Vec6> {
    check_solve_inputs(l, e, damping)?;
    let lt = l.transpose();
    let a: Mat6 = lt * l + Mat6::identity() * (damping * damping);
    let b: Vec6 = lt * e;
    finite(&b)?;
    let x = Lu::<6>::new(&a)?.solve(&b);
    finite(&x)?;
    Ok(x)
}

/// Which interaction matrix `L_hat` the IBVS law inverts (paper Sec IV-A.1; docs/method.md §5,
/// §3 item 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LhatVariant {
    /// `L_hat = (L(s) + L(s_d)) / 2`, then `pinv` of that (the paper's choice, default).
    #[default]
    Mean,
    /// `L_hat = L(s)`, at the current (triangulated) corners.
    Current,
    /// `L_hat = L(s_d)`, at the triangulated desired corners (constant during a run).
    Desired,
}

/// The matrix `L_hat` of the IBVS law `u = -lambda pinv(L_hat)(s - s_d)` (paper Sec IV-A.1;
/// docs/method.md §5): `(L(s) + L(s_d)) / 2` for [`LhatVariant::Mean`] (the mean of the matrices, to
/// be pseudo-inverted afterwards, docs/method.md §3 item 6), `L(s)` for [`LhatVariant::Current`],
/// `L(s_d)` for [`LhatVariant::Desired`]. Units as in [`stack`]; both inputs must use the same
/// row order and the same reference point convention.
pub fn lhat<const R: usize>(
    variant: LhatVariant,
    l_current: &SMatrix<f64, R, 6>,
    l_desired: &SMatrix<f64, R, 6>,
) -> SMatrix<f64, R, 6> {
    match variant {
        LhatVariant::Mean => (l_current + l_desired) * 0.5,
        LhatVariant::Current => *l_current,
        LhatVariant::Desired => *l_desired,
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use crate::Mat3;
    use crate::marker::{CORNERS, SquareMarker};
    use crate::rigs::rig_o;
    use crate::so3::{exp, ry, rz};
    use proptest::prelude::*;

    /// The object-twist rows in the second form of docs/method.md §5,
    /// `K_c[:2,:2] L(x,y,Z) [[R_c0, S(o_c) R_c0], [0, R_c0]]`; used only to cross-check
    /// [`object_rows`] in tests.
    fn object_rows_via_camera_twist(cam: &Camera, p_i: &Vec3, o: &Vec3) -> SMatrix<f64, 2, 6> {
        let pc = cam.to_camera(p_i);
        let oc = cam.to_camera(o);
        let l = interaction_matrix(pc.x / pc.z, pc.y / pc.z, pc.z);
        let k = &cam.intrinsics;
        let k2 = Matrix2::new(k.fx, k.skew, 0.0, k.fy);
        let r: Mat3 = cam.r_c0;
        let mut w = Mat6::zeros();
        w.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        w.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&oc) * r));
        w.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        k2 * l * w
    }

    type L16 = SMatrix<f64, 16, 6>;
    type V16 = SVector<f64, 16>;

    /// Deterministic xorshift64* generator for reproducible "random" test data.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in [0, 1).
        fn unit(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
        fn vec3(&mut self, half: f64) -> Vec3 {
            Vec3::new(
                self.range(-half, half),
                self.range(-half, half),
                self.range(-half, half),
            )
        }
        fn mat16(&mut self) -> L16 {
            L16::from_fn(|_, _| self.range(-1.0, 1.0))
        }
        fn vec16(&mut self) -> V16 {
            V16::from_fn(|_, _| self.range(-1.0, 1.0))
        }
    }

    /// A rig-O Monte-Carlo-like pose (docs/method.md §9): centre in `(0,0,0) +- (0.25,0.20,0.25)`,
    /// `R = Ry(-45 deg) Rz(psi) exp(S(tau (cos beta, sin beta, 0)))`, `tau <= 35 deg`.
    fn pose_o(a: [f64; 6]) -> (Vec3, Mat3) {
        let p = Vec3::new(
            0.25 * (2.0 * a[0] - 1.0),
            0.20 * (2.0 * a[1] - 1.0),
            0.25 * (2.0 * a[2] - 1.0),
        );
        let psi = core::f64::consts::PI * (2.0 * a[3] - 1.0);
        let beta = 2.0 * core::f64::consts::PI * a[4];
        let tau = 35f64.to_radians() * libm::sqrt(a[5]);
        let r = ry(-45f64.to_radians())
            * rz(psi)
            * exp(&(Vec3::new(libm::cos(beta), libm::sin(beta), 0.0) * tau));
        (p, r)
    }

    fn corners_o(a: [f64; 6]) -> ([Vec3; CORNERS], Vec3) {
        let (p, r) = pose_o(a);
        (SquareMarker::default().corners(&p, &r), p)
    }

    /// Ideal pixels of `N` points in both cameras.
    fn project_all<const N: usize>(
        rig: &StereoRig,
        pts: &[Vec3; N],
    ) -> Result<([Vec2; N], [Vec2; N])> {
        let mut l = [Vec2::zeros(); N];
        let mut r = [Vec2::zeros(); N];
        for ((p, a), b) in pts.iter().zip(l.iter_mut()).zip(r.iter_mut()) {
            *a = rig.left.project_ideal_labelled(p, 0)?;
            *b = rig.right.project_ideal_labelled(p, 1)?;
        }
        Ok((l, r))
    }

    /// Moves `p` rigidly for time `t` with the object twist `[v; w]` about reference point `o`:
    /// `p(t) = o + v t + exp(S(w) t)(p - o)`, so `dp/dt(0) = v + w x (p - o)` (docs/method.md §1).
    fn moved(p: &Vec3, o: &Vec3, twist: &Vec6, t: f64) -> Vec3 {
        let v = twist.fixed_rows::<3>(0).into_owned();
        let w = twist.fixed_rows::<3>(3).into_owned();
        o + v * t + exp(&(w * t)) * (p - o)
    }

    fn unit_twist(k: usize) -> Vec6 {
        let mut u = Vec6::zeros();
        u[k] = 1.0;
        u
    }

    /// Central finite-difference Jacobian (px per unit twist) of the pixel projection of `p`
    /// moving rigidly about `o`, column by column; `h` in s.
    fn fd_rows(cam: &Camera, p: &Vec3, o: &Vec3, h: f64) -> SMatrix<f64, 2, 6> {
        let mut j = SMatrix::<f64, 2, 6>::zeros();
        for k in 0..6 {
            let u = unit_twist(k);
            let plus = cam.project_ideal(&moved(p, o, &u, h)).unwrap();
            let minus = cam.project_ideal(&moved(p, o, &u, -h)).unwrap();
            j.set_column(k, &((plus - minus) / (2.0 * h)));
        }
        j
    }

    /// Max over entries of `|a - b|` divided by the max entry of `|b|` (a matrix-relative error).
    fn rel_err<const R: usize, const C: usize>(
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
    ) -> f64 {
        (a - b).abs().max() / b.abs().max()
    }

    // ---------- interaction matrix ----------

    #[test]
    fn interaction_matrix_matches_fd_of_a_point_moving_in_camera_frame() {
        // Fixed camera, point P moving with dP/dt = v_c + w_c x P: d(X/Z, Y/Z)/dt = L [v_c; w_c].
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let h = 1e-6;
        let mut worst = 0.0f64;
        for _ in 0..50 {
            let pc = Vec3::new(
                rng.range(-0.5, 0.5),
                rng.range(-0.5, 0.5),
                rng.range(0.5, 2.0),
            );
            let l = interaction_matrix(pc.x / pc.z, pc.y / pc.z, pc.z);
            let mut fd = SMatrix::<f64, 2, 6>::zeros();
            for k in 0..6 {
                let u = unit_twist(k);
                let f = |t: f64| {
                    let q = moved(&pc, &Vec3::zeros(), &u, t);
                    Vec2::new(q.x / q.z, q.y / q.z)
                };
                fd.set_column(k, &((f(h) - f(-h)) / (2.0 * h)));
            }
            worst = worst.max(rel_err(&l, &fd));
        }
        assert!(worst < 1e-7, "interaction matrix vs FD: {worst:e}");
    }

    #[test]
    fn printed_variant_differs_in_exactly_the_three_listed_entries() {
        let (x, y, z) = (0.3, -0.2, 1.4);
        let l = interaction_matrix(x, y, z);
        let p = interaction_matrix_paper_printed(x, y, z);
        let wrong = [(0, 5), (1, 3), (1, 5)];
        for r in 0..2 {
            for c in 0..6 {
                if wrong.contains(&(r, c)) {
                    assert!((l[(r, c)] - p[(r, c)]).abs() > 1e-3, "({r},{c})");
                } else {
                    assert_eq!(l[(r, c)], p[(r, c)], "({r},{c})");
                }
            }
        }
        assert_eq!(p[(0, 5)], -x);
        assert_eq!(p[(1, 3)], 1.0 + y * y);
        assert_eq!(p[(1, 5)], y);
        assert_eq!(l[(0, 5)], -y);
        assert_eq!(l[(1, 3)], -(1.0 + y * y));
        assert_eq!(l[(1, 5)], x);
    }

    // ---------- object rows ----------

    #[test]
    fn object_rows_forms_agree_and_match_fd_at_random_poses() {
        let rig = rig_o().unwrap().rig;
        let mut rng = Rng(0xdead_beef_cafe_f00d);
        let h = 1e-6;
        let (mut worst_forms, mut worst_fd, mut worst_fd_rigid_lin) = (0.0f64, 0.0f64, 0.0f64);
        let mut poses = 0;
        while poses < 200 {
            let a = core::array::from_fn(|_| rng.unit());
            let (corners, o) = corners_o(a);
            // lever arm reference deliberately off the centre too
            let o_ref = o + rng.vec3(0.1);
            if project_all(&rig, &corners).is_err() {
                continue;
            }
            poses += 1;
            for p in &corners {
                for (cam, id) in [(&rig.left, 0u8), (&rig.right, 1u8)] {
                    for oo in [&o, &o_ref] {
                        let a1 = object_rows_labelled(cam, p, oo, id).unwrap();
                        let a2 = object_rows_via_camera_twist(cam, p, oo);
                        worst_forms = worst_forms.max(rel_err(&a1, &a2));
                        let fd = fd_rows(cam, p, oo, h);
                        worst_fd = worst_fd.max(rel_err(&a1, &fd));
                        // also a linearly moving point p + t (v + w x (p - o))
                        let mut fdl = SMatrix::<f64, 2, 6>::zeros();
                        for k in 0..6 {
                            let u = unit_twist(k);
                            let v = u.fixed_rows::<3>(0).into_owned();
                            let w = u.fixed_rows::<3>(3).into_owned();
                            let d = v + w.cross(&(p - oo));
                            let pp = cam.project_ideal(&(p + d * h)).unwrap();
                            let pm = cam.project_ideal(&(p - d * h)).unwrap();
                            fdl.set_column(k, &((pp - pm) / (2.0 * h)));
                        }
                        worst_fd_rigid_lin = worst_fd_rigid_lin.max(rel_err(&a1, &fdl));
                    }
                }
            }
        }
        std::eprintln!(
            "object_rows over {poses} rig-O poses: two forms max rel diff {worst_forms:.3e}; \
             vs central FD (h = 1e-6, rigid motion) max rel err {worst_fd:.3e}; \
             (linear motion) {worst_fd_rigid_lin:.3e}"
        );
        assert!(worst_forms < 1e-12, "forms disagree: {worst_forms:e}");
        assert!(worst_fd < 1e-5, "rows vs FD: {worst_fd:e}");
        assert!(
            worst_fd_rigid_lin < 1e-5,
            "rows vs FD: {worst_fd_rigid_lin:e}"
        );
    }

    #[test]
    fn object_rows_of_the_printed_matrix_fail_the_fd_test() {
        // The FD test must be able to fail: the printed eq (1) does not pass it.
        let rig = rig_o().unwrap().rig;
        let (corners, o) = corners_o([0.3, 0.7, 0.4, 0.2, 0.6, 0.5]);
        let cam = &rig.left;
        let p = &corners[0];
        let pc = cam.to_camera(p);
        let oc = cam.to_camera(&o);
        let lp = interaction_matrix_paper_printed(pc.x / pc.z, pc.y / pc.z, pc.z);
        let k2 = Matrix2::new(cam.intrinsics.fx, 0.0, 0.0, cam.intrinsics.fy);
        let mut w = Mat6::zeros();
        w.fixed_view_mut::<3, 3>(0, 0).copy_from(&cam.r_c0);
        w.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(skew(&oc) * cam.r_c0));
        w.fixed_view_mut::<3, 3>(3, 3).copy_from(&cam.r_c0);
        let printed = k2 * lp * w;
        let fd = fd_rows(cam, p, &o, 1e-6);
        assert!(rel_err(&printed, &fd) > 1e-2);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn prop_stack_times_twist_matches_fd_of_feature_vector(
            a in proptest::array::uniform6(0.0f64..1.0),
            t in proptest::array::uniform6(-1.0f64..1.0),
        ) {
            let rig = rig_o().unwrap().rig;
            let (corners, o) = corners_o(a);
            prop_assume!(project_all(&rig, &corners).is_ok());
            let twist = Vec6::from_column_slice(&t);
            let l: L16 = stack(&rig, &corners, &o).unwrap();
            let h = 1e-6;
            let s_at = |dt: f64| {
                let pts = corners.map(|p| moved(&p, &o, &twist, dt));
                let (pl, pr) = project_all(&rig, &pts).unwrap();
                feature_vector::<CORNERS, 16>(&pl, &pr)
            };
            let fd = (s_at(h) - s_at(-h)) / (2.0 * h);
            let an = l * twist;
            let err = (an - fd).abs().max() / an.abs().max().max(1.0);
            prop_assert!(err < 1e-5, "err {err:e}");
        }

        #[test]
        fn prop_forms_agree(
            a in proptest::array::uniform6(0.0f64..1.0),
            off in proptest::array::uniform3(-0.2f64..0.2),
        ) {
            let rig = rig_o().unwrap().rig;
            let (corners, o) = corners_o(a);
            prop_assume!(project_all(&rig, &corners).is_ok());
            let oo = o + Vec3::from_column_slice(&off);
            for p in &corners {
                for cam in [&rig.left, &rig.right] {
                    let a1 = object_rows(cam, p, &oo).unwrap();
                    let a2 = object_rows_via_camera_twist(cam, p, &oo);
                    prop_assert!(rel_err(&a1, &a2) < 1e-12);
                }
            }
        }
    }

    #[test]
    fn stack_order_and_camera_labels() {
        let rig = rig_o().unwrap().rig;
        let (corners, o) = corners_o([0.5, 0.5, 0.5, 0.3, 0.1, 0.4]);
        let l: L16 = stack(&rig, &corners, &o).unwrap();
        for (i, p) in corners.iter().enumerate() {
            let rl = object_rows(&rig.left, p, &o).unwrap();
            let rr = object_rows(&rig.right, p, &o).unwrap();
            assert_eq!(l.fixed_view::<2, 6>(4 * i, 0), rl);
            assert_eq!(l.fixed_view::<2, 6>(4 * i + 2, 0), rr);
        }
        let (pl, pr) = project_all(&rig, &corners).unwrap();
        let s: V16 = feature_vector(&pl, &pr);
        for i in 0..CORNERS {
            assert_eq!(s[4 * i], pl[i].x);
            assert_eq!(s[4 * i + 1], pl[i].y);
            assert_eq!(s[4 * i + 2], pr[i].x);
            assert_eq!(s[4 * i + 3], pr[i].y);
        }
        // behind the right camera (x beyond its centre, looking towards -x): label 1
        let mut bad = corners;
        bad[2] = Vec3::new(2.0, 0.0, 0.3);
        match stack::<CORNERS, 16>(&rig, &bad, &o) {
            Err(Error::BehindCamera { camera: 1, depth }) => assert!(depth < 0.0),
            other => panic!("expected right BehindCamera, got {other:?}"),
        }
        // behind the left camera: label 0
        bad[2] = Vec3::new(0.0, 0.0, -2.0);
        match stack::<CORNERS, 16>(&rig, &bad, &o) {
            Err(Error::BehindCamera { camera: 0, .. }) => {}
            other => panic!("expected left BehindCamera, got {other:?}"),
        }
        // exactly on the left centre plane
        assert!(matches!(
            object_rows_labelled(&rig.left, &Vec3::new(0.1, 0.0, -1.5), &o, 0),
            Err(Error::BehindCamera { camera: 0, .. })
        ));
    }

    #[test]
    fn triangulate_corners_recovers_truth_and_mean() {
        let rig = rig_o().unwrap().rig;
        let (corners, o) = corners_o([0.2, 0.8, 0.6, 0.9, 0.3, 0.7]);
        let (pl, pr) = project_all(&rig, &corners).unwrap();
        let (tri, o_hat) = triangulate_corners(&rig, &pl, &pr).unwrap();
        for (a, b) in tri.iter().zip(corners.iter()) {
            assert!((a - b).norm() < 1e-10, "{a} vs {b}");
        }
        // the square's corner mean is its centre
        assert!((o_hat - o).norm() < 1e-10);
        let empty: [Vec2; 0] = [];
        assert_eq!(
            triangulate_corners(&rig, &empty, &empty).unwrap_err(),
            Error::InvalidParameter
        );
    }

    // ---------- solvers ----------

    /// Orthonormal 16x6 `U` and 6x6 `V` from QR of random matrices.
    fn random_orthonormal(rng: &mut Rng) -> (L16, Mat6) {
        let u = rng.mat16().qr().q();
        let v = Mat6::from_fn(|_, _| rng.range(-1.0, 1.0)).qr().q();
        (u, v)
    }

    fn with_singular_values(u: &L16, v: &Mat6, s: [f64; 6]) -> L16 {
        u * Mat6::from_diagonal(&Vec6::from_column_slice(&s)) * v.transpose()
    }

    /// Full pseudo-inverse assembled column by column from `pinv_solve(L, e_k)`.
    fn pinv_matrix(l: &L16, thr: f64) -> SMatrix<f64, 6, 16> {
        let mut p = SMatrix::<f64, 6, 16>::zeros();
        for k in 0..16 {
            let mut e = V16::zeros();
            e[k] = 1.0;
            p.set_column(k, &pinv_solve(l, &e, thr).unwrap().0);
        }
        p
    }

    #[test]
    fn pinv_matches_normal_equations_and_penrose_conditions() {
        let mut rng = Rng(0x0bad_c0de_1234_5678);
        for _ in 0..20 {
            let l = rng.mat16();
            let e = rng.vec16();
            let (x, cond) = pinv_solve(&l, &e, 1e-12).unwrap();
            let ne = Lu::<6>::new(&(l.transpose() * l))
                .unwrap()
                .solve(&(l.transpose() * e));
            assert!((x - ne).norm() < 1e-10 * ne.norm().max(1.0), "{x} vs {ne}");
            let s = l.singular_values();
            assert!((cond - s.max() / s.min()).abs() < 1e-9 * cond);
            let p = pinv_matrix(&l, 1e-12);
            assert!((l * p * l - l).abs().max() < 1e-12);
            assert!((p * l * p - p).abs().max() < 1e-12);
            assert!(((l * p).transpose() - l * p).abs().max() < 1e-12);
            assert!(((p * l).transpose() - p * l).abs().max() < 1e-12);
        }
    }

    #[test]
    fn pinv_threshold_on_rank_deficient_matrix() {
        let mut rng = Rng(0x5eed_5eed_5eed_5eed);
        let (u, v) = random_orthonormal(&mut rng);
        let e = rng.vec16();
        // s_6 / s_1 = 1e-10
        let sv = [10.0, 7.0, 3.0, 2.0, 1.0, 1e-9];
        let l = with_singular_values(&u, &v, sv);
        // exact minimum-norm solution with s_6 dropped, and with it kept
        let mut dropped = Vec6::zeros();
        let mut kept = Vec6::zeros();
        for (k, sk) in sv.iter().enumerate() {
            let c = u.column(k).dot(&e) / sk;
            kept += v.column(k) * c;
            if k < 5 {
                dropped += v.column(k) * c;
            }
        }
        let (x_thr, cond1) = pinv_solve(&l, &e, 1e-8).unwrap();
        assert!(
            (x_thr - dropped).norm() < 1e-9 * dropped.norm(),
            "{x_thr} vs {dropped}"
        );
        assert!(x_thr.dot(&v.column(5)).abs() < 1e-9);
        let (x_all, cond2) = pinv_solve(&l, &e, 1e-12).unwrap();
        // the kept component is ~1e9 in size; the solution follows it
        assert!(
            (x_all - kept).norm() < 1e-4 * kept.norm(),
            "{x_all} vs {kept}"
        );
        assert!(x_all.norm() > 1e6 * x_thr.norm());
        // cond ignores the threshold
        assert!((cond1 / 1e10 - 1.0).abs() < 1e-4, "{cond1:e}");
        assert_eq!(cond1, cond2);

        // exactly rank deficient (two equal columns): huge or infinite cond, finite answer
        let mut l2 = rng.mat16();
        let c0 = l2.column(0).into_owned();
        l2.set_column(3, &c0);
        let (x2, cond3) = pinv_solve(&l2, &e, 1e-10).unwrap();
        assert!(cond3 > 1e12, "{cond3:e}");
        // the minimum-norm solution splits the duplicated column's weight equally
        assert!((x2[0] - x2[3]).abs() < 1e-9);
        let p = pinv_matrix(&l2, 1e-10);
        assert!((l2 * p * l2 - l2).abs().max() < 1e-12);
        // and the zero matrix: x = 0, cond = inf
        let (x0, c0) = pinv_solve(&L16::zeros(), &e, 0.0).unwrap();
        assert_eq!(x0, Vec6::zeros());
        assert_eq!(c0, f64::INFINITY);
        assert_eq!(
            pinv_solve(&l, &e, -1.0).unwrap_err(),
            Error::InvalidParameter
        );
    }

    #[test]
    fn dls_tends_to_pinv_as_damping_vanishes() {
        let mut rng = Rng(0x0123_4567_89ab_cdef);
        let l = rng.mat16();
        let e = rng.vec16();
        let (x_pinv, _) = pinv_solve(&l, &e, 1e-12).unwrap();
        let mut last = f64::INFINITY;
        for mu in [1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-6] {
            let d = (dls_solve(&l, &e, mu).unwrap() - x_pinv).norm();
            assert!(d < last, "not decreasing at mu = {mu}: {d:e} >= {last:e}");
            last = d;
        }
        assert!(last < 1e-10, "{last:e}");
        assert!((dls_solve(&l, &e, 0.0).unwrap() - x_pinv).norm() < 1e-10);
        // large damping shrinks the step
        assert!(dls_solve(&l, &e, 1e3).unwrap().norm() < 1e-3 * x_pinv.norm());
        // rank-deficient L: DLS approaches the minimum-norm pinv solution
        let (u, v) = random_orthonormal(&mut rng);
        let lr = with_singular_values(&u, &v, [5.0, 4.0, 3.0, 2.0, 1.0, 0.0]);
        let (xr, _) = pinv_solve(&lr, &e, 1e-10).unwrap();
        let dr = (dls_solve(&lr, &e, 1e-4).unwrap() - xr).norm();
        assert!(dr < 1e-6, "{dr:e}");
        assert_eq!(
            dls_solve(&l, &e, -1e-3).unwrap_err(),
            Error::InvalidParameter
        );
    }

    #[test]
    fn lhat_variants() {
        let mut rng = Rng(42);
        let a = rng.mat16();
        let b = rng.mat16();
        assert_eq!(LhatVariant::default(), LhatVariant::Mean);
        assert_eq!(lhat(LhatVariant::Mean, &a, &b), (a + b) / 2.0);
        assert_eq!(lhat(LhatVariant::Current, &a, &b), a);
        assert_eq!(lhat(LhatVariant::Desired, &a, &b), b);
    }

    #[test]
    fn ibvs_step_reduces_the_feature_error() {
        // One small step of u = -lambda pinv(L_hat)(s - s_d) must reduce |s - s_d| (sanity check of
        // signs through the whole chain: stack, feature_vector, pinv, rigid motion).
        let rig = rig_o().unwrap().rig;
        let a = [0.5, 0.5, 0.5, 0.55, 0.2, 0.3];
        let (corners, o) = corners_o(a);
        let (cd, od) = corners_o([0.55, 0.45, 0.52, 0.5, 0.2, 0.3]);
        let (ll, lr) = project_all(&rig, &corners).unwrap();
        let (dl, dr) = project_all(&rig, &cd).unwrap();
        let s: V16 = feature_vector(&ll, &lr);
        let sd: V16 = feature_vector(&dl, &dr);
        let (tc, oc) = triangulate_corners(&rig, &ll, &lr).unwrap();
        let (td, odh) = triangulate_corners(&rig, &dl, &dr).unwrap();
        assert!((odh - od).norm() < 1e-9);
        let lc: L16 = stack(&rig, &tc, &oc).unwrap();
        // L(s_d) from the triangulated desired corners, with the twist referred to the current o.
        let ld: L16 = stack(&rig, &td, &oc).unwrap();
        for variant in [
            LhatVariant::Mean,
            LhatVariant::Current,
            LhatVariant::Desired,
        ] {
            let lh = lhat(variant, &lc, &ld);
            let (x, _) = pinv_solve(&lh, &(s - sd), 1e-10).unwrap();
            let u = -x * 5.0;
            let pts = corners.map(|p| moved(&p, &o, &u, 1e-3));
            let (nl, nr) = project_all(&rig, &pts).unwrap();
            let s1: V16 = feature_vector(&nl, &nr);
            assert!(
                (s1 - sd).norm() < (s - sd).norm(),
                "{variant:?}: {} -> {}",
                (s - sd).norm(),
                (s1 - sd).norm()
            );
        }
    }

    // ---------- bad numbers ----------

    #[test]
    fn nan_inputs_give_non_finite() {
        let rig = rig_o().unwrap().rig;
        let (corners, o) = corners_o([0.5; 6]);
        let nan = Vec3::new(f64::NAN, 0.0, 0.0);
        assert_eq!(
            object_rows(&rig.left, &nan, &o).unwrap_err(),
            Error::NonFinite
        );
        assert_eq!(
            object_rows(&rig.left, &corners[0], &nan).unwrap_err(),
            Error::NonFinite
        );
        let mut c = corners;
        c[1] = Vec3::new(0.0, f64::INFINITY, 0.0);
        assert_eq!(
            stack::<CORNERS, 16>(&rig, &c, &o).unwrap_err(),
            Error::NonFinite
        );
        assert_eq!(
            stack::<CORNERS, 16>(&rig, &corners, &nan).unwrap_err(),
            Error::NonFinite
        );
        let l: L16 = stack(&rig, &corners, &o).unwrap();
        let mut ln = l;
        ln[(7, 2)] = f64::NAN;
        let e = V16::repeat(1.0);
        let mut en = e;
        en[3] = f64::NAN;
        assert_eq!(pinv_solve(&ln, &e, 1e-10).unwrap_err(), Error::NonFinite);
        assert_eq!(pinv_solve(&l, &en, 1e-10).unwrap_err(), Error::NonFinite);
        assert_eq!(pinv_solve(&l, &e, f64::NAN).unwrap_err(), Error::NonFinite);
        assert_eq!(dls_solve(&ln, &e, 0.1).unwrap_err(), Error::NonFinite);
        assert_eq!(dls_solve(&l, &en, 0.1).unwrap_err(), Error::NonFinite);
        assert_eq!(dls_solve(&l, &e, f64::NAN).unwrap_err(), Error::NonFinite);
        let px = [Vec2::new(f64::NAN, 1.0); CORNERS];
        let ok = [Vec2::new(300.0, 200.0); CORNERS];
        assert_eq!(
            triangulate_corners(&rig, &px, &ok).unwrap_err(),
            Error::NonFinite
        );
        // a camera with NaN intrinsics (fields are public) is caught on the output
        let mut cam = rig.left;
        cam.intrinsics.fx = f64::NAN;
        assert_eq!(
            object_rows(&cam, &corners[0], &o).unwrap_err(),
            Error::NonFinite
        );
    }

    fn weird() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => -1e3f64..1e3,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(0.0),
            1 => Just(1e300),
            1 => Just(-1e-300),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn prop_never_panics_on_bad_numbers(
            m in proptest::collection::vec(weird(), 96),
            v in proptest::collection::vec(weird(), 16),
            p in proptest::collection::vec(weird(), 6),
            thr in weird(),
        ) {
            let rig = rig_o().unwrap().rig;
            let l = L16::from_column_slice(&m);
            let e = V16::from_column_slice(&v);
            let any_bad = m.iter().chain(v.iter()).any(|x| !x.is_finite());
            let r = pinv_solve(&l, &e, thr);
            if any_bad || !thr.is_finite() {
                prop_assert_eq!(r.unwrap_err(), Error::NonFinite);
            }
            if let Ok((x, c)) = r {
                prop_assert!(x.iter().all(|x| x.is_finite()));
                prop_assert!(c >= 1.0);
            }
            let d = dls_solve(&l, &e, thr);
            if let Ok(x) = d {
                prop_assert!(x.iter().all(|x| x.is_finite()));
            }
            let pt = Vec3::new(p[0], p[1], p[2]);
            let o = Vec3::new(p[3], p[4], p[5]);
            let rr = object_rows_labelled(&rig.right, &pt, &o, 1);
            if let Ok(rows) = rr {
                prop_assert!(rows.iter().all(|x| x.is_finite()));
            }
            let _ = stack::<1, 4>(&rig, &[pt], &o);
            let _ = triangulate_corners(&rig, &[Vec2::new(p[0], p[1])], &[Vec2::new(p[2], p[3])]);
        }
    }
}
