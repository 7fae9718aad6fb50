//! Fixed-size linear algebra that never allocates or panics: a 6x6 (and general `N x N`) LU with
//! partial pivoting, the blockwise solve of `J_img = blockdiag(J_X, J_w)` (docs/method.md §7), and
//! 2-norm condition numbers by SVD.

use crate::error::{Error, Result, finite};
use crate::{Mat3, Vec3};
use nalgebra::{SMatrix, SVector};

/// An LU factorisation `P A = L U` of an `N x N` matrix with partial (row) pivoting.
///
/// Built by [`Lu::new`]; solving never fails once built. Intended for `N <= 6` (the robot chain).
///
/// The factors are stored as `N` row arrays and every loop runs over compile-time bounds, so
/// the compiler unrolls them into straight-line code with no index checks. The arithmetic is
/// the textbook Doolittle elimination in a fixed order (the same operations, in the same order,
/// as the nalgebra-indexed version this replaced: the results are identical to the last bit,
/// `tests::lu_matches_the_reference_bit_for_bit`).
#[derive(Debug, Clone, Copy)]
pub struct Lu<const N: usize> {
    /// Row `i` of the combined factors: `L` (unit diagonal, not stored) below, `U` on and above.
    rows: [[f64; N]; N],
    perm: [usize; N],
}

/// `row[j]` (0 if out of range, which the callers' compile-time bounds exclude).
#[inline(always)]
fn at<const N: usize>(row: &[f64; N], j: usize) -> f64 {
    row.get(j).copied().unwrap_or(0.0)
}

impl<const N: usize> Lu<N> {
    /// Factorises `a`. Returns [`Error::NonFinite`] for non-finite input and [`Error::Singular`]
    /// if a pivot is below `1e-300` or below `1e-14 * max|a_ij|`.
    pub fn new(a: &SMatrix<f64, N, N>) -> Result<Self> {
        // nalgebra stores columns: the columns of the transpose are the rows of `a`.
        let mut rows: [[f64; N]; N] = a.transpose().data.0;
        let mut finite = true;
        let mut scale = 0.0f64;
        for row in rows.iter() {
            for v in row.iter() {
                finite &= v.is_finite();
                scale = scale.max(v.abs());
            }
        }
        if !finite {
            return Err(Error::NonFinite);
        }
        if scale == 0.0 {
            return Err(Error::Singular);
        }
        let tiny = (scale * 1e-14).max(1e-300);
        let mut perm = [0usize; N];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        for k in 0..N {
            // pivot search in column k, rows k..N (the first largest)
            let mut piv = k;
            let mut best = 0.0;
            for (i, row) in rows.iter().enumerate().skip(k) {
                let v = at(row, k).abs();
                if v > best {
                    best = v;
                    piv = i;
                }
            }
            if best < tiny {
                return Err(Error::Singular);
            }
            if piv != k {
                rows.swap(k, piv);
                perm.swap(k, piv);
            }
            let (top, below) = rows.split_at_mut(k + 1);
            let Some(pivot_row) = top.last() else {
                return Err(Error::Singular);
            };
            let d = at(pivot_row, k);
            for row in below.iter_mut() {
                let f = at(row, k) / d;
                if let Some(x) = row.get_mut(k) {
                    *x = f;
                }
                for j in (k + 1)..N {
                    let ukj = at(pivot_row, j);
                    if let Some(x) = row.get_mut(j) {
                        *x -= f * ukj;
                    }
                }
            }
        }
        Ok(Self { rows, perm })
    }

    /// Solves `A x = b` with the stored factors.
    pub fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let mut x = [0.0f64; N];
        for (xi, &p) in x.iter_mut().zip(self.perm.iter()) {
            *xi = b.get(p).copied().unwrap_or(0.0);
        }
        self.substitute(&mut x);
        SVector::<f64, N>::from(x)
    }

    /// Forward substitution with the unit-lower `L`, then back substitution with `U`, in place.
    #[inline(always)]
    fn substitute(&self, x: &mut [f64; N]) {
        for (i, row) in self.rows.iter().enumerate() {
            let mut s = at(x, i);
            for j in 0..i {
                s -= at(row, j) * at(x, j);
            }
            if let Some(xi) = x.get_mut(i) {
                *xi = s;
            }
        }
        for (i, row) in self.rows.iter().enumerate().rev() {
            let mut s = at(x, i);
            for j in (i + 1)..N {
                s -= at(row, j) * at(x, j);
            }
            if let Some(xi) = x.get_mut(i) {
                *xi = s / at(row, i);
            }
        }
    }

    /// Determinant of the factorised matrix.
    pub fn determinant(&self) -> f64 {
        let mut d = 1.0;
        for (i, row) in self.rows.iter().enumerate() {
            d *= at(row, i);
        }
        // parity of the permutation
        let mut seen = [false; N];
        let mut sign = 1.0;
        for start in 0..N {
            if seen.get(start).copied().unwrap_or(true) {
                continue;
            }
            let mut len = 0usize;
            let mut j = start;
            while let Some(false) = seen.get(j).copied() {
                if let Some(s) = seen.get_mut(j) {
                    *s = true;
                }
                j = self.perm.get(j).copied().unwrap_or(start);
                len += 1;
            }
            if len.is_multiple_of(2) {
                sign = -sign;
            }
        }
        d * sign
    }

    /// Inverse of the factorised matrix, column by column (`A^-1 e_j`).
    pub fn inverse(&self) -> SMatrix<f64, N, N> {
        let mut inv = SMatrix::<f64, N, N>::zeros();
        for (j, mut col) in inv.column_iter_mut().enumerate() {
            let mut x = [0.0f64; N];
            for (xi, &p) in x.iter_mut().zip(self.perm.iter()) {
                *xi = if p == j { 1.0 } else { 0.0 };
            }
            self.substitute(&mut x);
            for (c, v) in col.iter_mut().zip(x.iter()) {
                *c = *v;
            }
        }
        inv
    }
}

/// 2-norm condition number `s_max / s_min` of a 3x3 matrix; `f64::INFINITY` if singular.
///
/// Closed form, no iteration: `cond = ||A||_2 ||A^-1||_2`, each norm the square root of the
/// largest eigenvalue of `M^T M` by the trigonometric solution of the characteristic cubic
/// (accurate relative to itself), with `A^-1` from the pivoted LU (backward stable). Neither step
/// loses the digits that the smallest eigenvalue of `A^T A`, or `det A`, lose when `A` is
/// ill-conditioned: it agrees with the SVD to 1e-6 relative up to cond 1e7 (tested).
pub fn cond3(a: &Mat3) -> Result<f64> {
    match inverse_cond3(a) {
        Ok((_, c)) => Ok(c),
        Err(Error::Singular) => Ok(f64::INFINITY),
        Err(e) => Err(e),
    }
}

/// `A^-1` and `cond(A)` of a 3x3 matrix together (see [`cond3`]): the inverse is computed for the
/// condition number anyway, so a caller that also solves with `A` gets it for free.
/// [`Error::Singular`] if `A` is (numerically) singular.
pub fn inverse_cond3(a: &Mat3) -> Result<(Mat3, f64)> {
    let inv = Lu::<3>::new(a)?.inverse();
    Ok((inv, exact_cond3(a, &inv)?))
}

/// The exact 2-norm `cond(A) = ||A||_2 ||A^-1||_2` from `A` and its inverse (see [`cond3`]).
fn exact_cond3(a: &Mat3, inv: &Mat3) -> Result<f64> {
    let s_max = libm::sqrt(lambda_max_sym3(&(a.transpose() * a)).max(0.0));
    let inv_s_min = libm::sqrt(lambda_max_sym3(&(inv.transpose() * inv)).max(0.0));
    let c = s_max * inv_s_min;
    if !c.is_finite() {
        return Err(Error::Singular);
    }
    Ok(c.max(1.0))
}

/// The Frobenius-norm bound of the 2-norm condition number, `||A||_F ||A^-1||_F >= cond_2(A)`.
///
/// For a 3x3 matrix with singular values `s1 >= s2 >= s3` the bound is
/// `sqrt((s1^2+s2^2+s3^2)(1/s1^2+1/s2^2+1/s3^2)) >= cond_2 sqrt(1 + 2/cond_2)`, i.e. it exceeds
/// `cond_2` by at least about one (relative `1/cond_2`, far above rounding), and it is at most
/// `3 cond_2`.
pub fn frobenius_cond_bound(a: &Mat3, inv: &Mat3) -> f64 {
    a.norm() * inv.norm()
}

/// How [`inverse_cond_bounded3`] obtained its condition number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CondKind {
    /// The exact 2-norm value ([`inverse_cond3`]).
    Exact,
    /// The Frobenius bound ([`frobenius_cond_bound`]), an upper bound of the exact value, returned
    /// because it is below the caller's lowest threshold.
    Bound,
}

/// `A^-1` and `cond(A)` as [`inverse_cond3`], except that the exact value (two eigenvalue
/// solves) is computed only when the Frobenius bound `||A||_F ||A^-1||_F` is not below
/// `exact_from`; below it the bound is returned ([`CondKind::Bound`]).
///
/// Every comparison `cond > T`, `cond >= T`, `cond < T` or `cond <= T` with `T >= exact_from`
/// decides the same as with the exact value: on the bound path `exact <= bound < exact_from <= T`.
/// `exact_from = 0` always computes the exact value (the result is then [`inverse_cond3`]'s,
/// bit for bit). The inverse is the same in both cases. [`Error::Singular`] as [`inverse_cond3`].
pub fn inverse_cond_bounded3(a: &Mat3, exact_from: f64) -> Result<(Mat3, f64, CondKind)> {
    let inv = inverse3(a)?;
    let bound = frobenius_cond_bound(a, &inv);
    if bound < exact_from {
        return Ok((inv, bound.max(1.0), CondKind::Bound));
    }
    Ok((inv, exact_cond3(a, &inv)?, CondKind::Exact))
}

/// `A^-1` of a 3x3 matrix: [`Lu::<3>::new`] then [`Lu::inverse`] written out as straight-line
/// scalar code (the same operations in the same order, the same errors; bit for bit the same
/// result, `tests::inverse3_matches_the_lu_bit_for_bit`), without the generic row arrays and
/// index checks.
pub fn inverse3(a: &Mat3) -> Result<Mat3> {
    let mut r = [
        [a.m11, a.m12, a.m13],
        [a.m21, a.m22, a.m23],
        [a.m31, a.m32, a.m33],
    ];
    if !r.iter().flatten().all(|v| v.is_finite()) {
        return Err(Error::NonFinite);
    }
    // max over the rows in order (max is exact: the order does not change the value)
    let scale = r.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
    if scale == 0.0 {
        return Err(Error::Singular);
    }
    let tiny = (scale * 1e-14).max(1e-300);
    let mut perm = [0usize, 1, 2];
    // k = 0: the first largest |a_i0|
    let (v0, v1, v2) = (r[0][0].abs(), r[1][0].abs(), r[2][0].abs());
    let (mut piv, mut best) = (0, 0.0);
    if v0 > best {
        best = v0;
    }
    if v1 > best {
        best = v1;
        piv = 1;
    }
    if v2 > best {
        best = v2;
        piv = 2;
    }
    if best < tiny {
        return Err(Error::Singular);
    }
    if piv != 0 {
        r.swap(0, piv);
        perm.swap(0, piv);
    }
    let [p0, mut r1, mut r2] = r;
    let d = p0[0];
    let f = r1[0] / d;
    r1 = [f, r1[1] - f * p0[1], r1[2] - f * p0[2]];
    let f = r2[0] / d;
    r2 = [f, r2[1] - f * p0[1], r2[2] - f * p0[2]];
    // k = 1
    let (v1, v2) = (r1[1].abs(), r2[1].abs());
    let (mut swap, mut best) = (false, 0.0);
    if v1 > best {
        best = v1;
    }
    if v2 > best {
        best = v2;
        swap = true;
    }
    if best < tiny {
        return Err(Error::Singular);
    }
    if swap {
        core::mem::swap(&mut r1, &mut r2);
        perm.swap(1, 2);
    }
    let f = r2[1] / r1[1];
    r2 = [r2[0], f, r2[2] - f * r1[2]];
    // k = 2
    let v2 = r2[2].abs();
    let best = if v2 > 0.0 { v2 } else { 0.0 };
    if best < tiny {
        return Err(Error::Singular);
    }
    // Column j of A^-1 solves L U x = P e_j, whose right side is the unit vector e_i with
    // perm[i] = j: solve for e_0, e_1, e_2 (the same operations on the same 0/1 values) and
    // put solution i in column perm[i].
    let solve = |b: [f64; 3]| {
        let x0 = b[0];
        let x1 = b[1] - r1[0] * x0;
        let x2 = b[2] - r2[0] * x0 - r2[1] * x1;
        let x2 = x2 / r2[2];
        let x1 = (x1 - r1[2] * x2) / r1[1];
        let x0 = (x0 - p0[1] * x1 - p0[2] * x2) / p0[0];
        [x0, x1, x2]
    };
    let mut inv = [[0.0f64; 3]; 3];
    for (i, b) in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        .into_iter()
        .enumerate()
    {
        if let Some(col) = perm.get(i).and_then(|&j| inv.get_mut(j)) {
            *col = solve(b);
        }
    }
    let [c0, c1, c2] = inv;
    Ok(Mat3::new(
        c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2],
    ))
}

/// The largest eigenvalue of a symmetric 3x3 matrix (trigonometric method).
fn lambda_max_sym3(g: &Mat3) -> f64 {
    let p1 = g.m12 * g.m12 + g.m13 * g.m13 + g.m23 * g.m23;
    let q = g.trace() / 3.0;
    let p2 = (g.m11 - q) * (g.m11 - q)
        + (g.m22 - q) * (g.m22 - q)
        + (g.m33 - q) * (g.m33 - q)
        + 2.0 * p1;
    let p = libm::sqrt(p2 / 6.0);
    if p == 0.0 {
        return q;
    }
    let b = (g - Mat3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    q + 2.0 * p * libm::cos(libm::acos(r) / 3.0)
}

/// 2-norm condition number of a 6x6 matrix (the robot chain, docs/method.md §7).
pub fn cond6(a: &nalgebra::Matrix6<f64>) -> Result<f64> {
    finite(a)?;
    let svd = a.try_svd(false, false, 1e-15, 500).ok_or(Error::Singular)?;
    let s = svd.singular_values;
    Ok(ratio(s.max(), s.min()))
}

fn ratio(max: f64, min: f64) -> f64 {
    if min > 0.0 { max / min } else { f64::INFINITY }
}

/// Solves the 3x3 system `a x = b` by LU with partial pivoting.
pub fn solve3(a: &Mat3, b: &Vec3) -> Result<Vec3> {
    finite(b)?;
    Ok(Lu::<3>::new(a)?.solve(b))
}

/// Solves `J_img x = b` for the block-diagonal `J_img = blockdiag(j_x, j_w)` (docs/method.md §7, eq 13):
/// the linear block and the angular block are solved independently, each by 3x3 LU.
/// `b` and `x` are `[linear; angular]`.
pub fn solve_block_diag(
    j_x: &Mat3,
    j_w: &Mat3,
    b: &nalgebra::Vector6<f64>,
) -> Result<nalgebra::Vector6<f64>> {
    let top = solve3(j_x, &b.fixed_rows::<3>(0).into_owned())?;
    let bot = solve3(j_w, &b.fixed_rows::<3>(3).into_owned())?;
    Ok(nalgebra::Vector6::new(
        top.x, top.y, top.z, bot.x, bot.y, bot.z,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The nalgebra-indexed LU this module had before the array version (the reference of the
    /// bit-for-bit test).
    mod reference {
        use crate::error::{Error, Result, finite};
        use nalgebra::{SMatrix, SVector};

        /// An LU factorisation `P A = L U` of an `N x N` matrix with partial (row) pivoting.
        ///
        /// Built by [`Lu::new`]; solving never fails once built. Intended for `N <= 6` (the robot chain).
        #[derive(Debug, Clone, Copy)]
        #[allow(dead_code)]
        pub struct RefLu<const N: usize> {
            lu: SMatrix<f64, N, N>,
            perm: [usize; N],
        }

        impl<const N: usize> RefLu<N> {
            /// Factorises `a`. Returns [`Error::NonFinite`] for non-finite input and [`Error::Singular`]
            /// if a pivot is below `1e-300` or below `1e-14 * max|a_ij|`.
            pub fn new(a: &SMatrix<f64, N, N>) -> Result<Self> {
                finite(a)?;
                let scale = a.abs().max();
                if scale == 0.0 {
                    return Err(Error::Singular);
                }
                let tiny = (scale * 1e-14).max(1e-300);
                let mut lu = *a;
                let mut perm = [0usize; N];
                for (i, p) in perm.iter_mut().enumerate() {
                    *p = i;
                }
                for k in 0..N {
                    // pivot search in column k, rows k..N
                    let mut piv = k;
                    let mut best = 0.0;
                    for i in k..N {
                        let v = lu.get((i, k)).map_or(0.0, |x| x.abs());
                        if v > best {
                            best = v;
                            piv = i;
                        }
                    }
                    if best < tiny {
                        return Err(Error::Singular);
                    }
                    if piv != k {
                        lu.swap_rows(k, piv);
                        perm.swap(k, piv);
                    }
                    let d = lu.get((k, k)).copied().unwrap_or(1.0);
                    for i in (k + 1)..N {
                        let f = lu.get((i, k)).copied().unwrap_or(0.0) / d;
                        if let Some(x) = lu.get_mut((i, k)) {
                            *x = f;
                        }
                        for j in (k + 1)..N {
                            let ukj = lu.get((k, j)).copied().unwrap_or(0.0);
                            if let Some(x) = lu.get_mut((i, j)) {
                                *x -= f * ukj;
                            }
                        }
                    }
                }
                Ok(Self { lu, perm })
            }

            /// Solves `A x = b` with the stored factors.
            pub fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
                let mut x = SVector::<f64, N>::zeros();
                for (i, &p) in self.perm.iter().enumerate() {
                    if let (Some(xi), Some(bp)) = (x.get_mut(i), b.get(p)) {
                        *xi = *bp;
                    }
                }
                // forward substitution with unit-lower L
                for i in 0..N {
                    let mut s = x.get(i).copied().unwrap_or(0.0);
                    for j in 0..i {
                        s -= self.lu.get((i, j)).copied().unwrap_or(0.0)
                            * x.get(j).copied().unwrap_or(0.0);
                    }
                    if let Some(xi) = x.get_mut(i) {
                        *xi = s;
                    }
                }
                // back substitution with U
                for i in (0..N).rev() {
                    let mut s = x.get(i).copied().unwrap_or(0.0);
                    for j in (i + 1)..N {
                        s -= self.lu.get((i, j)).copied().unwrap_or(0.0)
                            * x.get(j).copied().unwrap_or(0.0);
                    }
                    let d = self.lu.get((i, i)).copied().unwrap_or(1.0);
                    if let Some(xi) = x.get_mut(i) {
                        *xi = s / d;
                    }
                }
                x
            }

            /// Determinant of the factorised matrix.
            pub fn determinant(&self) -> f64 {
                let mut d = 1.0;
                for i in 0..N {
                    d *= self.lu.get((i, i)).copied().unwrap_or(0.0);
                }
                // parity of the permutation
                let mut seen = [false; N];
                let mut sign = 1.0;
                for start in 0..N {
                    if seen.get(start).copied().unwrap_or(true) {
                        continue;
                    }
                    let mut len = 0usize;
                    let mut j = start;
                    while let Some(false) = seen.get(j).copied() {
                        if let Some(s) = seen.get_mut(j) {
                            *s = true;
                        }
                        j = self.perm.get(j).copied().unwrap_or(start);
                        len += 1;
                    }
                    if len.is_multiple_of(2) {
                        sign = -sign;
                    }
                }
                d * sign
            }

            /// Inverse of the factorised matrix, column by column.
            pub fn inverse(&self) -> SMatrix<f64, N, N> {
                let mut inv = SMatrix::<f64, N, N>::zeros();
                for j in 0..N {
                    let mut e = SVector::<f64, N>::zeros();
                    if let Some(x) = e.get_mut(j) {
                        *x = 1.0;
                    }
                    inv.set_column(j, &self.solve(&e));
                }
                inv
            }
        }
    }

    fn bits<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> [u64; 36] {
        let mut b = [0u64; 36];
        for (o, v) in b.iter_mut().zip(m.iter()) {
            *o = v.to_bits();
        }
        b
    }

    fn lu_case<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> bool {
        let (new, old) = (Lu::<N>::new(a), reference::RefLu::<N>::new(a));
        match (new, old) {
            (Ok(n), Ok(o)) => {
                assert_eq!(bits(&n.solve(b)), bits(&o.solve(b)), "solve of {a}");
                assert_eq!(bits(&n.inverse()), bits(&o.inverse()), "inverse of {a}");
                assert_eq!(n.determinant().to_bits(), o.determinant().to_bits());
                true
            }
            (Err(en), Err(eo)) => {
                assert_eq!(en, eo);
                false
            }
            (n, o) => panic!("{a}: {:?} vs {:?}", n.map(|_| ()), o.map(|_| ())),
        }
    }

    #[test]
    fn lu_matches_the_reference_bit_for_bit() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut r = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut ok = 0;
        for k in 0..3000 {
            // well and badly scaled, near-singular (two almost equal rows), exact zeros
            let s = libm::pow(10.0, 6.0 * r());
            let mut a6 = nalgebra::Matrix6::from_fn(|_, _| r() * s);
            let mut a3 = Mat3::from_fn(|_, _| r() * s);
            match k % 4 {
                1 => {
                    let row = a6.row(0) * (1.0 + 1e-13 * r());
                    a6.set_row(3, &row);
                    let row3 = a3.row(1) * (1.0 + 1e-15 * r());
                    a3.set_row(2, &row3);
                }
                2 => {
                    a6[(2, 2)] = 0.0;
                    a6[(0, 0)] = 0.0;
                    a3[(0, 0)] = 0.0;
                }
                3 => {
                    a6.set_row(5, &nalgebra::RowVector6::zeros());
                }
                _ => {}
            }
            let b6 = nalgebra::Vector6::from_fn(|_, _| r());
            let b3 = Vec3::from_fn(|_, _| r());
            ok += usize::from(lu_case(&a6, &b6)) + usize::from(lu_case(&a3, &b3));
        }
        let nan = Mat3::new(f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        lu_case(&nan, &Vec3::zeros());
        lu_case(&Mat3::zeros(), &Vec3::zeros());
        assert!(ok > 3000, "{ok}");
    }
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn lu6_solves_and_inverts() {
        let a = Matrix6::from_fn(|i, j| {
            let (i, j) = (i as f64, j as f64);
            libm::sin(1.3 * i + 0.7 * j) + if i == j { 3.0 } else { 0.0 }
        });
        let b = Vector6::new(1.0, -2.0, 0.5, 3.0, 0.0, 1.5);
        let lu = Lu::new(&a).unwrap();
        let x = lu.solve(&b);
        assert!((a * x - b).norm() < 1e-12);
        assert!((a * lu.inverse() - Matrix6::identity()).abs().max() < 1e-12);
        assert!((lu.determinant() - a.determinant()).abs() < 1e-9 * a.determinant().abs());
    }

    #[test]
    fn lu_needs_pivoting_and_reports_singular() {
        let a = Mat3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 2.0);
        let lu = Lu::new(&a).unwrap();
        assert!((lu.determinant() + 2.0).abs() < 1e-15);
        let s = Mat3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0);
        assert_eq!(Lu::new(&s).unwrap_err(), Error::Singular);
        let n = Mat3::new(f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(Lu::new(&n).unwrap_err(), Error::NonFinite);
    }

    #[test]
    fn closed_form_cond_matches_svd_even_when_ill_conditioned() {
        for k in 0..200 {
            let t = f64::from(k);
            let u = crate::so3::exp(&Vec3::new(
                libm::sin(t),
                libm::cos(1.3 * t),
                0.5 * libm::sin(0.7 * t),
            ));
            let v = crate::so3::exp(&Vec3::new(libm::cos(2.1 * t), 0.3, libm::sin(1.9 * t)));
            let s = Vec3::new(
                1.0,
                libm::pow(10.0, -(t % 7.0)),
                libm::pow(10.0, -(t % 13.0) / 2.0),
            );
            let a = u * Mat3::from_diagonal(&s) * v * 300.0;
            let svd = a.try_svd(false, false, 1e-15, 500).unwrap();
            let c_svd = svd.singular_values.max() / svd.singular_values.min();
            let c = cond3(&a).unwrap();
            // acos near 1 (two equal top singular values) limits it to ~sqrt(eps) relative
            assert!(
                (c - c_svd).abs() <= 1e-6 * c_svd,
                "{c} vs {c_svd} for s = {s}"
            );
        }
        assert_eq!(cond3(&Mat3::zeros()).unwrap(), f64::INFINITY);
        assert_eq!(cond3(&(Mat3::identity() * 5.0)).unwrap(), 1.0);
    }

    #[test]
    fn frobenius_bound_decides_as_the_exact_value_at_every_threshold() {
        // Matrices of known cond c (rotations around diag(1, s, 1/c)) swept across thresholds,
        // including c just below, at and above each threshold.
        let thresholds = [1.5, 10.0, 300.0, 500.0, 1e3, 1e4, 1e6];
        let rot = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let rot2 = nalgebra::Rotation3::from_euler_angles(-1.2, 0.4, 0.25).into_inner();
        let mut bound_paths = 0;
        for &t in &thresholds {
            for k in -40..=40 {
                let c = (t * (1.0 + f64::from(k) * 1e-3)).max(1.0);
                for s in [1.0, 0.5, 1.0 / c.sqrt()] {
                    let a = rot
                        * Mat3::from_diagonal(&Vec3::new(1.0, s.max(1.0 / c), 1.0 / c))
                        * rot2
                        * 7.0;
                    let (inv_e, exact) = inverse_cond3(&a).unwrap();
                    for &from in &thresholds {
                        let (inv_b, cond, kind) = inverse_cond_bounded3(&a, from).unwrap();
                        assert_eq!(inv_b, inv_e);
                        assert!(cond >= exact, "bound {cond} < exact {exact}");
                        if kind == CondKind::Bound {
                            bound_paths += 1;
                            assert!(cond < from);
                        } else {
                            assert_eq!(cond, exact);
                        }
                        for &thr in thresholds.iter().filter(|&&thr| thr >= from) {
                            assert_eq!(cond > thr, exact > thr, "c {c} from {from} thr {thr}");
                            assert_eq!(cond <= thr, exact <= thr);
                            assert_eq!(cond < thr, exact < thr);
                        }
                    }
                }
            }
        }
        assert!(bound_paths > 100, "{bound_paths}");
        // exact_from = 0: always the exact value.
        let a = rot * 3.0;
        assert_eq!(
            inverse_cond_bounded3(&a, 0.0).unwrap(),
            (
                inverse_cond3(&a).unwrap().0,
                inverse_cond3(&a).unwrap().1,
                CondKind::Exact
            )
        );
        assert_eq!(
            inverse_cond_bounded3(&Mat3::zeros(), 1e3),
            Err(Error::Singular)
        );
    }

    #[test]
    fn inverse3_matches_the_lu_bit_for_bit() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut r = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (mut ok, mut singular) = (0, 0);
        for k in 0..20000 {
            let s = libm::pow(10.0, 6.0 * r());
            let mut a = Mat3::from_fn(|_, _| r() * s);
            match k % 6 {
                1 => {
                    let row = a.row(1) * (1.0 + 1e-15 * r());
                    a.set_row(2, &row);
                }
                2 => a[(0, 0)] = 0.0,
                3 => {
                    a[(0, 0)] = 0.0;
                    a[(1, 1)] = 0.0;
                    a[(2, 0)] = 0.0;
                }
                4 => a.set_row(k % 3, &nalgebra::RowVector3::zeros()),
                5 => a[(k % 3, (k / 3) % 3)] = [f64::NAN, f64::INFINITY][k % 2],
                _ => {}
            }
            match (inverse3(&a), Lu::<3>::new(&a).map(|lu| lu.inverse())) {
                (Ok(n), Ok(o)) => {
                    assert_eq!(n.map(f64::to_bits), o.map(f64::to_bits), "{a}");
                    ok += 1;
                }
                (Err(en), Err(eo)) => {
                    assert_eq!(en, eo, "{a}");
                    singular += 1;
                }
                (n, o) => panic!("{a}: {n:?} vs {o:?}"),
            }
        }
        assert_eq!(inverse3(&Mat3::zeros()), Err(Error::Singular));
        assert!(ok > 10000 && singular > 3000, "{ok} {singular}");
    }

    #[test]
    fn cond_of_diag() {
        let a = Mat3::from_diagonal(&Vec3::new(1.0, 10.0, 100.0));
        assert!((cond3(&a).unwrap() - 100.0).abs() < 1e-9);
    }
}
