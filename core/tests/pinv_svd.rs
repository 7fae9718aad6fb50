//! The classical law's pseudo-inverse (`ibvs::pinv_solve`, docs/method.md §5 "Control"): the SVD
//! it uses must rebuild `L`, and the pseudo-inverse it applies must satisfy the four Moore-Penrose
//! identities, on the matrices where nalgebra's `try_svd` with `eps = f64::EPSILON` stopped
//! unconverged (tripod rig, `classical_current`, dt = 1 ms) and on random near-degenerate ones
//! (the two largest singular values within 0 .. 1 %). The SVD is the one-sided Jacobi of
//! `ibvs::pinv_svd`.

use nalgebra::{Matrix6, SMatrix, SVector};
use proptest::prelude::*;
use vcc_core::ibvs::{pinv_solve, pinv_svd};

/// Iteration budget for the reproduction with nalgebra's `try_svd`.
const SVD_MAX_ITER: usize = 1000;

type L16 = SMatrix<f64, 16, 6>;
type P16 = SMatrix<f64, 6, 16>;

/// The 16x6 matrices of `data/pinv_unconverged_tripod.txt` (column-major, one per line).
fn tripod_matrices() -> Vec<L16> {
    include_str!("data/pinv_unconverged_tripod.txt")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            assert_eq!(v.len(), 96);
            L16::from_column_slice(&v)
        })
        .collect()
}

/// `||U S V^T - L||_F / ||L||_F` of nalgebra's direct SVD of `L` at tolerance `eps` (the old route).
fn old_rebuild_error(l: &L16, eps: f64) -> f64 {
    let svd = l.try_svd(true, true, eps, SVD_MAX_ITER).unwrap();
    let u = svd.u.unwrap();
    let v_t = svd.v_t.unwrap();
    let rebuilt = u * Matrix6::from_diagonal(&svd.singular_values) * v_t;
    (rebuilt - l).norm() / l.norm()
}

/// `||U S V^T - L||_F / ||L||_F` and `max |U^T U - I|`, `max |V V^T - I|` of the SVD `pinv_solve`
/// uses (`ibvs::pinv_svd`).
fn rebuild_error(l: &L16) -> (f64, f64, f64) {
    let svd = pinv_svd(l).unwrap();
    let u = svd.u();
    let rebuilt = u * Matrix6::from_diagonal(&svd.s) * svd.v_t;
    (
        (rebuilt - l).norm() / l.norm(),
        (u.transpose() * u - Matrix6::identity()).abs().max(),
        (svd.v_t * svd.v_t.transpose() - Matrix6::identity())
            .abs()
            .max(),
    )
}

/// The pseudo-inverse assembled column by column from `pinv_solve(L, e_k)` (no threshold).
fn pinv_matrix(l: &L16) -> P16 {
    let mut p = P16::zeros();
    for k in 0..16 {
        let mut e = SVector::<f64, 16>::zeros();
        e[k] = 1.0;
        p.set_column(k, &pinv_solve(l, &e, 0.0).unwrap().0);
    }
    p
}

/// The largest relative violation of the four Moore-Penrose identities
/// `L P L = L`, `P L P = P`, `(L P)^T = L P`, `(P L)^T = P L`.
fn penrose_violation(l: &L16, p: &P16) -> f64 {
    let lp = l * p;
    let pl = p * l;
    [
        (l * p * l - l).norm() / l.norm(),
        (p * l * p - p).norm() / p.norm(),
        (lp.transpose() - lp).norm() / lp.norm(),
        (pl.transpose() - pl).norm() / pl.norm(),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// Relative distance of `pinv_solve(L, e)` from the normal-equations solution (full rank `L`).
fn normal_equations_error(l: &L16, e: &SVector<f64, 16>) -> f64 {
    let x = pinv_solve(l, e, 0.0).unwrap().0;
    let x_ne = (l.transpose() * l)
        .lu()
        .solve(&(l.transpose() * e))
        .unwrap();
    (x - x_ne).norm() / x_ne.norm()
}

#[test]
fn the_old_tolerance_fails_on_the_tripod_matrices() {
    // the reproduction: nalgebra's direct SVD with eps = f64::EPSILON rebuilds these badly
    let ms = tripod_matrices();
    assert_eq!(ms.len(), 8);
    for l in &ms {
        let old = old_rebuild_error(l, f64::EPSILON);
        assert!(old > 1e-4, "old tolerance rebuilt to {old:e}");
    }
}

#[test]
fn pinv_is_exact_on_the_tripod_matrices() {
    for (i, l) in tripod_matrices().iter().enumerate() {
        let (err, u_orth, v_orth) = rebuild_error(l);
        assert!(err < 1e-13, "matrix {i}: ||USV^T - L|| / ||L|| = {err:e}");
        assert!(u_orth < 1e-13 && v_orth < 1e-13, "{u_orth:e} {v_orth:e}");
        let p = pinv_matrix(l);
        let pv = penrose_violation(l, &p);
        assert!(pv < 1e-10, "matrix {i}: Penrose violation {pv:e}");
        let e = SVector::<f64, 16>::from_fn(|r, _| ((r * 7 + i) % 5) as f64 - 2.0);
        let ne = normal_equations_error(l, &e);
        assert!(ne < 1e-9, "matrix {i}: pinv e vs normal equations {ne:e}");
    }
}

/// A random orthonormal `16x6` `U` and `6x6` `V` from QR of the given entries.
fn orthonormal(a: &[f64], b: &[f64]) -> Option<(L16, Matrix6<f64>)> {
    let ua = L16::from_column_slice(a);
    let vb = Matrix6::from_column_slice(b);
    // skip the (measure-zero) rank-deficient draws
    if ua.svd(false, false).singular_values.min() < 1e-3
        || vb.svd(false, false).singular_values.min() < 1e-3
    {
        return None;
    }
    Some((ua.qr().q(), vb.qr().q()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Matrices like the classical law's: scale `a` (px per unit twist), the top two singular
    /// values `a` and `a (1 - delta)` with `delta` in [0, 1e-2] (the failing case had 0.2 %), the
    /// others spread down to cond 1e4.
    #[test]
    fn pinv_is_exact_on_near_degenerate_matrices(
        ua in proptest::collection::vec(-1.0f64..1.0, 96),
        vb in proptest::collection::vec(-1.0f64..1.0, 36),
        scale_exp in -1.0f64..4.0,
        delta in prop_oneof![Just(0.0), 0.0f64..1e-2],
        rest in proptest::collection::vec(-4.0f64..-0.01, 4),
    ) {
        let Some((u, v)) = orthonormal(&ua, &vb) else { return Ok(()); };
        let a = 10f64.powf(scale_exp);
        let mut s = [a, a * (1.0 - delta), 0.0, 0.0, 0.0, 0.0];
        for (k, r) in rest.iter().enumerate() {
            s[k + 2] = a * 10f64.powf(*r);
        }
        let l = u * Matrix6::from_diagonal(&SVector::<f64, 6>::from_column_slice(&s)) * v.transpose();
        let (err, u_orth, v_orth) = rebuild_error(&l);
        prop_assert!(err < 1e-13, "||USV^T - L|| / ||L|| = {err:e}");
        prop_assert!(u_orth < 1e-13 && v_orth < 1e-13, "{u_orth:e} {v_orth:e}");
        let sv = pinv_svd(&l).unwrap().s;
        let mut sorted = sv.as_slice().to_vec();
        sorted.sort_by(|x, y| y.partial_cmp(x).unwrap());
        let mut want_sorted = s.to_vec();
        want_sorted.sort_by(|x, y| y.partial_cmp(x).unwrap());
        for (got, want) in sorted.iter().zip(want_sorted.iter()) {
            prop_assert!((got - want).abs() <= 1e-11 * a, "singular value {got} vs {want}");
        }
        let p = pinv_matrix(&l);
        let pv = penrose_violation(&l, &p);
        // backward stable: each identity loses about eps cond (the unconverged SVD this must
        // catch was off by 1e-4 .. 1e-2 at cond 15)
        let cond = s[0] / s.iter().copied().fold(f64::INFINITY, f64::min);
        prop_assert!(pv < 20.0 * f64::EPSILON * cond, "Penrose violation {pv:e} at cond {cond:e}");
    }
}
