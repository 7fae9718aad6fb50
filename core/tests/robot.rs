//! Properties of the robot model (docs/method.md §7, §8) on the UR5 and on a second, non-UR5 chain
//! (a PUMA-like DH table with joint offsets, general inertia tensors, tilted gravity and
//! friction): kinematics against finite differences, the UR5 closed-form `det J`, `M` SPD,
//! `Mdot - 2C` skew, `C` = Christoffel symbols of a finite-difference `M`, `C(q,x)y = C(q,y)x`,
//! the regressor against the RNEA, forward dynamics against the RNEA, `g = dU/dq`, energy
//! conservation of an RK4 trajectory and NaN handling.
//!
//! `measured_agreements` prints the worst errors over a deterministic sample (run with
//! `--nocapture`); `regressor_timing` prints a rough timing (meaningful with `--release`).

use core::f64::consts::PI;
use nalgebra::{Cholesky, Matrix6, SMatrix};
use proptest::prelude::*;
use vcc_core::robot::{
    Chain, ChainParams, DhJoint, Friction, Gravity, JointLimits, LinkInertia, STANDARD_GRAVITY, ur5,
};
use vcc_core::so3::{exp, vee};
use vcc_core::{Error, Mat3, Mat6, Vec3, Vec6};

/// A PUMA-560-like standard DH table with non-zero offsets, rotated (non-diagonal) inertia
/// tensors, a tilted gravity vector and friction.
fn other_params() -> ChainParams {
    let dh = [
        DhJoint::new(0.30, 0.0, PI / 2.0, 0.1),
        DhJoint::new(0.0, 0.4318, 0.0, -PI / 2.0),
        DhJoint::new(0.15005, 0.0203, -PI / 2.0, PI / 2.0),
        DhJoint::new(0.4318, 0.0, PI / 2.0, 0.0),
        DhJoint::new(0.0, 0.0, -PI / 2.0, 0.2),
        DhJoint::new(0.0563, 0.01, 0.0, -0.3),
    ];
    let masses = [5.0, 17.4, 4.8, 0.82, 0.34, 0.09];
    let coms = [
        Vec3::new(0.0, -0.05, 0.02),
        Vec3::new(-0.3638, 0.006, 0.2275),
        Vec3::new(-0.0203, -0.0141, 0.070),
        Vec3::new(0.0, 0.019, 0.0),
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.003, -0.002, 0.032),
    ];
    let moments = [
        Vec3::new(0.35, 0.30, 0.20),
        Vec3::new(0.13, 0.524, 0.539),
        Vec3::new(0.066, 0.070, 0.0125),
        Vec3::new(1.8e-3, 1.3e-3, 1.8e-3),
        Vec3::new(0.3e-3, 0.4e-3, 0.3e-3),
        Vec3::new(0.15e-3, 0.15e-3, 0.04e-3),
    ];
    let mut links = [LinkInertia::point_mass(0.0, Vec3::zeros()); 6];
    for (k, l) in links.iter_mut().enumerate() {
        // principal axes rotated away from the link frame: all six tensor entries non-zero
        let r = exp(&Vec3::new(0.3 + 0.1 * k as f64, -0.5, 0.7 - 0.2 * k as f64));
        *l = LinkInertia {
            mass: masses[k],
            com: coms[k],
            inertia_com: r * Mat3::from_diagonal(&moments[k]) * r.transpose(),
        };
    }
    ChainParams {
        dh,
        links,
        friction: Friction {
            viscous: Vec6::new(1.5, 2.0, 1.0, 0.3, 0.2, 0.1),
            coulomb: Vec6::new(3.0, 4.0, 2.0, 0.5, 0.4, 0.3),
        },
        gravity: Vec3::new(0.8, -1.2, -9.7),
        limits: JointLimits {
            torque: Vec6::repeat(100.0),
            speed: Vec6::repeat(3.0),
        },
    }
}

/// Chain 0 = UR5, chain 1 = the other arm (with friction), chain 2 = the other arm without
/// friction (for the energy test).
fn chain(i: usize) -> Chain {
    match i {
        0 => Chain::ur5(),
        1 => Chain::new(&other_params()).unwrap(),
        _ => Chain::new(&ChainParams {
            friction: Friction::ZERO,
            ..other_params()
        })
        .unwrap(),
    }
}

fn v6(a: [f64; 6]) -> Vec6 {
    Vec6::from(a)
}

fn unit(k: usize) -> Vec6 {
    let mut e = Vec6::zeros();
    e[k] = 1.0;
    e
}

// ---------------------------------------------------------------- measured quantities

/// Max abs error of the Jacobian against central differences of FK (h = 1e-6): linear rows
/// `dp_6/dq`, angular rows `vee(dR/dq R^T)`.
fn jacobian_fd_error(c: &Chain, q: &Vec6) -> f64 {
    let j = c.jacobian(q).unwrap();
    let h = 1e-6;
    let r0 = c.flange(q).unwrap().r;
    let mut fd = Mat6::zeros();
    for k in 0..6 {
        let p = c.flange(&(q + unit(k) * h)).unwrap();
        let m = c.flange(&(q - unit(k) * h)).unwrap();
        let dp = (p.t - m.t) / (2.0 * h);
        let w = vee(&((p.r - m.r) / (2.0 * h) * r0.transpose()));
        fd.set_column(k, &Vec6::new(dp.x, dp.y, dp.z, w.x, w.y, w.z));
    }
    (j - fd).abs().max()
}

/// Relative error of `Jdot qdot` against `(J(q + h qdot) - J(q - h qdot)) qdot / 2h`.
fn jdot_fd_error(c: &Chain, q: &Vec6, qd: &Vec6) -> f64 {
    let a = c.jdot_qdot(q, qd).unwrap();
    let h = 1e-6;
    let fd =
        (c.jacobian(&(q + qd * h)).unwrap() - c.jacobian(&(q - qd * h)).unwrap()) * qd / (2.0 * h);
    (a - fd).norm() / (qd.norm_squared().max(1e-3))
}

/// Relative error of `Jdot(q, qdot)` against `(J(q + h qdot) - J(q - h qdot)) / 2h`, and of
/// `Jdot qdot` against `jdot_qdot`.
fn jacobian_dot_error(c: &Chain, q: &Vec6, qd: &Vec6) -> (f64, f64) {
    let jd = c.jacobian_dot(q, qd).unwrap();
    let h = 1e-6;
    let fd = (c.jacobian(&(q + qd * h)).unwrap() - c.jacobian(&(q - qd * h)).unwrap()) / (2.0 * h);
    let scale = jd.abs().max().max(1e-6);
    let a = c.jdot_qdot(q, qd).unwrap();
    (
        (jd - fd).abs().max() / scale,
        (jd * qd - a).norm() / a.norm().max(1e-6),
    )
}

/// `Mdot` along `qdot` by central differences (h = 1e-6).
fn mdot(c: &Chain, q: &Vec6, qd: &Vec6) -> Mat6 {
    let h = 1e-6;
    (c.mass_matrix(&(q + qd * h)).unwrap() - c.mass_matrix(&(q - qd * h)).unwrap()) / (2.0 * h)
}

/// `|Mdot - 2C + (Mdot - 2C)^T|_max / |Mdot|_max` (skew residual, relative).
fn skew_residual(c: &Chain, q: &Vec6, qd: &Vec6) -> f64 {
    let n = mdot(c, q, qd) - c.coriolis_matrix(q, qd).unwrap() * 2.0;
    (n + n.transpose()).abs().max() / mdot(c, q, qd).abs().max().max(1e-9)
}

/// Relative error of `C` against the Christoffel symbols of a central-difference `M`
/// (`dM/dq_k`, h = 1e-6).
fn christoffel_error(c: &Chain, q: &Vec6, qd: &Vec6) -> f64 {
    let h = 1e-6;
    let dm: Vec<Mat6> = (0..6)
        .map(|k| {
            (c.mass_matrix(&(q + unit(k) * h)).unwrap()
                - c.mass_matrix(&(q - unit(k) * h)).unwrap())
                / (2.0 * h)
        })
        .collect();
    let cm = Mat6::from_fn(|i, j| {
        (0..6)
            .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
            .sum()
    });
    let cc = c.coriolis_matrix(q, qd).unwrap();
    (cc - cm).abs().max() / cc.abs().max().max(1e-9)
}

/// Relative residual of `Y(q, qdot, qdot, qddot) Theta = RNEA(q, qdot, qddot) [+ friction]`.
fn regressor_residual(c: &Chain, q: &Vec6, qd: &Vec6, qdd: &Vec6) -> (f64, f64) {
    let y = c.regressor(q, qd, qd, qdd).unwrap();
    let tau = c.rnea(q, qd, qdd, Gravity::On).unwrap();
    let rigid = (y * c.theta() - tau).norm() / tau.norm().max(1.0);
    let yf = c.regressor_friction(q, qd, qd, qdd).unwrap();
    let tauf = c.inverse_dynamics(q, qd, qdd).unwrap();
    let fric = (yf * c.theta_friction() - tauf).norm() / tauf.norm().max(1.0);
    (rigid, fric)
}

/// Relative residual of `Y(q, qdot, qdot_r, qddot_r) Theta = M qddot_r + C(q, qdot) qdot_r + g`
/// with independent `qdot_r`, `qddot_r` (matrix forms on the right).
fn regressor_general_residual(c: &Chain, q: &Vec6, qd: &Vec6, qr: &Vec6, qrr: &Vec6) -> f64 {
    let y = c.regressor_friction(q, qd, qr, qrr).unwrap();
    let rhs = c.mass_matrix(q).unwrap() * qrr
        + c.coriolis_matrix(q, qd).unwrap() * qr
        + c.gravity(q).unwrap()
        + c.friction_params().viscous.component_mul(qr)
        + c.friction_params()
            .coulomb
            .component_mul(&qd.map(|v| (v / 0.01).tanh()));
    (y * c.theta_friction() - rhs).norm() / rhs.norm().max(1.0)
}

/// Relative error of `forward_dynamics(q, qdot, inverse_dynamics(q, qdot, qddot))` vs `qddot`.
fn forward_dynamics_error(c: &Chain, q: &Vec6, qd: &Vec6, qdd: &Vec6) -> f64 {
    let tau = c.inverse_dynamics(q, qd, qdd).unwrap();
    let back = c.forward_dynamics(q, qd, &tau).unwrap();
    (back - qdd).norm() / qdd.norm().max(1.0)
}

/// Relative error of `g(q)` against central differences of the potential energy.
fn gravity_fd_error(c: &Chain, q: &Vec6) -> f64 {
    // five-point stencil (truncation O(h^4)) at h = 1e-3: the two-point difference at h = 1e-6
    // it replaces had a rounding error of ~eps |U| / h ~ 1e-8, at the tolerance (one random
    // proptest case in CI reached 1.36e-8)
    let h = 1e-3;
    let g = c.gravity(q).unwrap();
    let u = |k: usize, s: f64| c.potential_energy(&(q + unit(k) * s)).unwrap();
    let fd = Vec6::from_fn(|k, _| {
        (u(k, -2.0 * h) - 8.0 * u(k, -h) + 8.0 * u(k, h) - u(k, 2.0 * h)) / (12.0 * h)
    });
    (g - fd).norm() / g.norm().max(1.0)
}

/// `|d/dt (T + U) - qdot^T (tau - friction)| / scale`, with `d/dt` by a five-point difference
/// along a path with the flow's tangent (`q + s qdot + s^2/2 qddot`, `qdot + s qddot`) and
/// `scale = |qdot^T M qddot| + |qdot^T (tau - friction)| + 1` (W).
fn power_balance_error(c: &Chain, q: &Vec6, qd: &Vec6, tau: &Vec6) -> f64 {
    let qdd = c.forward_dynamics(q, qd, tau).unwrap();
    // time step scaled to the fastest joint acceleration; five-point stencil (error O(h^4))
    let h = 1e-4 / (1.0 + qdd.amax().sqrt());
    let e = |s: f64| {
        let qq = q + qd * s + qdd * (0.5 * s * s);
        let vv = qd + qdd * s;
        c.kinetic_energy(&qq, &vv).unwrap() + c.potential_energy(&qq).unwrap()
    };
    let de = (e(-2.0 * h) - 8.0 * e(-h) + 8.0 * e(h) - e(2.0 * h)) / (12.0 * h);
    let power = qd.dot(&(tau - c.friction(qd).unwrap()));
    let scale = qd.dot(&(c.mass_matrix(q).unwrap() * qdd)).abs() + power.abs() + 1.0;
    (de - power).abs() / scale
}

/// RK4 at 1 kHz for 2 s of the unforced, frictionless chain (chain 0 or 2). Returns
/// `max_t |E(t) - E(0)| / max_t T(t)` (energy drift relative to the kinetic-energy scale).
fn rk4_energy_drift(c: &Chain, q0: &Vec6, qd0: &Vec6) -> f64 {
    let dt = 1e-3;
    let tau = Vec6::zeros();
    let f = |q: &Vec6, v: &Vec6| (*v, c.forward_dynamics(q, v, &tau).unwrap());
    let energy = |q: &Vec6, v: &Vec6| {
        let t = c.kinetic_energy(q, v).unwrap();
        (t + c.potential_energy(q).unwrap(), t)
    };
    let (mut q, mut v) = (*q0, *qd0);
    let (e0, t0) = energy(&q, &v);
    let (mut worst, mut tmax) = (0.0f64, t0);
    for _ in 0..2000 {
        let (k1q, k1v) = f(&q, &v);
        let (k2q, k2v) = f(&(q + k1q * (dt / 2.0)), &(v + k1v * (dt / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (dt / 2.0)), &(v + k2v * (dt / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * dt), &(v + k3v * dt));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        let (e, t) = energy(&q, &v);
        worst = worst.max((e - e0).abs());
        tmax = tmax.max(t);
    }
    worst / tmax
}

// ---------------------------------------------------------------- property tests

fn angles() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-PI..PI)
}

fn speeds() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-PI..PI)
}

/// The proptest case that reached 1.36e-8 with the two-point difference (CI, stop 13).
#[test]
fn gravity_gradient_at_a_case_that_failed_the_two_point_difference() {
    let q = v6([-2.7429784683488605, 3.0433643566763067, 0.0, 0.0, 0.0, 0.0]);
    let e = gravity_fd_error(&chain(1), &q);
    println!("gravity fd error {e:e}");
    assert!(e < 1e-8, "{e:e}");
}

fn accels() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-10.0f64..10.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn jacobian_matches_fk_differences(ch in 0usize..2, q in angles()) {
        let e = jacobian_fd_error(&chain(ch), &v6(q));
        prop_assert!(e < 1e-8, "chain {ch}: {e:e}");
    }

    #[test]
    fn jdot_qdot_matches_differences(ch in 0usize..2, q in angles(), qd in speeds()) {
        let e = jdot_fd_error(&chain(ch), &v6(q), &v6(qd));
        prop_assert!(e < 1e-7, "chain {ch}: {e:e}");
    }

    #[test]
    fn jacobian_dot_matches_differences(ch in 0usize..2, q in angles(), qd in speeds()) {
        let (e, e2) = jacobian_dot_error(&chain(ch), &v6(q), &v6(qd));
        prop_assert!(e < 1e-7 && e2 < 1e-12, "chain {ch}: {e:e} {e2:e}");
    }

    #[test]
    fn ur5_closed_form_determinant(q in angles()) {
        let c = Chain::ur5();
        let q = v6(q);
        let det = c.jacobian(&q).unwrap().determinant();
        let cf = ur5::det_jacobian(&q);
        prop_assert!((det - cf).abs() < 1e-12, "{det} vs {cf}");
    }

    #[test]
    fn mass_matrix_is_spd(ch in 0usize..2, q in angles()) {
        let m = chain(ch).mass_matrix(&v6(q)).unwrap();
        prop_assert!((m - m.transpose()).abs().max() == 0.0);
        let eig = m.symmetric_eigenvalues();
        prop_assert!(eig.min() > 1e-6, "chain {ch}: eigenvalues {eig}");
        prop_assert!(Cholesky::new(m).is_some());
    }

    #[test]
    fn mdot_minus_2c_is_skew(ch in 0usize..2, q in angles(), qd in speeds()) {
        let e = skew_residual(&chain(ch), &v6(q), &v6(qd));
        prop_assert!(e < 1e-7, "chain {ch}: {e:e}");
    }

    #[test]
    fn coriolis_is_christoffel(ch in 0usize..2, q in angles(), qd in speeds()) {
        let e = christoffel_error(&chain(ch), &v6(q), &v6(qd));
        prop_assert!(e < 1e-7, "chain {ch}: {e:e}");
    }

    #[test]
    fn coriolis_is_symmetric_in_its_arguments(
        ch in 0usize..2, q in angles(), x in speeds(), y in speeds()
    ) {
        // C(q, x) y = C(q, y) x, and C(q, x) x = RNEA(q, x, 0) without gravity
        let c = chain(ch);
        let (q, x, y) = (v6(q), v6(x), v6(y));
        let a = c.coriolis_matrix(&q, &x).unwrap() * y;
        let b = c.coriolis_matrix(&q, &y).unwrap() * x;
        prop_assert!((a - b).norm() < 1e-12 * (1.0 + a.norm()), "{a} vs {b}");
        let cx = c.coriolis_matrix(&q, &x).unwrap() * x;
        prop_assert!((cx - c.coriolis_vector(&q, &x).unwrap()).norm() < 1e-12 * (1.0 + cx.norm()));
    }

    #[test]
    fn regressor_equals_rnea(ch in 0usize..2, q in angles(), qd in speeds(), qdd in accels()) {
        let (r, f) = regressor_residual(&chain(ch), &v6(q), &v6(qd), &v6(qdd));
        prop_assert!(r < 1e-12 && f < 1e-12, "chain {ch}: rigid {r:e} friction {f:e}");
    }

    #[test]
    fn regressor_is_the_slotine_li_form(
        ch in 0usize..2, q in angles(), qd in speeds(), qr in speeds(), qrr in accels()
    ) {
        let e = regressor_general_residual(&chain(ch), &v6(q), &v6(qd), &v6(qr), &v6(qrr));
        prop_assert!(e < 1e-12, "chain {ch}: {e:e}");
    }

    #[test]
    fn forward_dynamics_inverts_rnea(ch in 0usize..2, q in angles(), qd in speeds(), qdd in accels()) {
        let e = forward_dynamics_error(&chain(ch), &v6(q), &v6(qd), &v6(qdd));
        prop_assert!(e < 1e-9, "chain {ch}: {e:e}");
    }

    #[test]
    fn gravity_is_the_potential_gradient(ch in 0usize..2, q in angles()) {
        let e = gravity_fd_error(&chain(ch), &v6(q));
        prop_assert!(e < 1e-8, "chain {ch}: {e:e}");
    }

    #[test]
    fn power_balance(ch in 0usize..2, q in angles(), qd in speeds(), tau in accels()) {
        // d/dt (T + U) = qdot^T (tau - friction)
        let e = power_balance_error(&chain(ch), &v6(q), &v6(qd), &v6(tau));
        prop_assert!(e < 1e-6, "chain {ch}: {e:e}");
    }

    #[test]
    fn nan_inputs_are_errors(ch in 0usize..2, k in 0usize..6, which in 0usize..4, inf in any::<bool>()) {
        let c = chain(ch);
        let ok = v6([0.3, -0.7, 1.1, 0.2, -0.4, 0.9]);
        let mut bad = ok;
        bad[k] = if inf { f64::INFINITY } else { f64::NAN };
        let arg = |i: usize| if i == which { bad } else { ok };
        let (a, b, d, e) = (arg(0), arg(1), arg(2), arg(3));
        let nf = Err::<(), _>(Error::NonFinite);
        prop_assert_eq!(c.regressor(&a, &b, &d, &e).map(|_| ()), nf);
        prop_assert_eq!(c.regressor_friction(&a, &b, &d, &e).map(|_| ()), nf);
        prop_assert_eq!(c.rnea(&a, &b, &d, Gravity::On).map(|_| ()), nf.filter3(which));
        prop_assert_eq!(c.inverse_dynamics(&a, &b, &d).map(|_| ()), nf.filter3(which));
        prop_assert_eq!(c.forward_dynamics(&a, &b, &d).map(|_| ()), nf.filter3(which));
        prop_assert_eq!(c.coriolis_matrix(&a, &b).map(|_| ()), nf.filter2(which));
        prop_assert_eq!(c.jdot_qdot(&a, &b).map(|_| ()), nf.filter2(which));
        prop_assert_eq!(c.jacobian_dot(&a, &b).map(|_| ()), nf.filter2(which));
        prop_assert_eq!(c.kinetic_energy(&a, &b).map(|_| ()), nf.filter2(which));
        prop_assert_eq!(c.coriolis_vector(&a, &b).map(|_| ()), nf.filter2(which));
        prop_assert_eq!(c.friction(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.forward_kinematics(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.jacobian(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.jacobian_cond(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.mass_matrix(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.gravity(&bad).map(|_| ()), nf);
        prop_assert_eq!(c.potential_energy(&bad).map(|_| ()), nf);
    }
}

/// `Err(NonFinite)` if the bad argument is among the first `n`, else `Ok(())`.
trait Filter {
    fn filter3(self, which: usize) -> Self;
    fn filter2(self, which: usize) -> Self;
}

impl Filter for Result<(), Error> {
    fn filter3(self, which: usize) -> Self {
        if which < 3 { self } else { Ok(()) }
    }
    fn filter2(self, which: usize) -> Self {
        if which < 2 { self } else { Ok(()) }
    }
}

// ---------------------------------------------------------------- deterministic tests

#[test]
fn ur5_flange_at_zero_and_limits() {
    let c = Chain::ur5();
    let p = c.flange(&Vec6::zeros()).unwrap().t;
    let want = Vec3::from(ur5::FLANGE_AT_ZERO);
    assert!((p - want).norm() < 1e-5, "{p}");
    // the exact value: (a2 + a3, -(d4 + d6), d1 - d5)
    assert!((p - Vec3::new(-0.81725, -0.19145, 0.089159 - 0.09465)).norm() < 1e-15);
    assert_eq!(
        c.limits().torque,
        v6([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
    );
    assert_eq!(c.limits().speed, Vec6::repeat(PI));
    assert_eq!(c.gravity_vector(), STANDARD_GRAVITY);
    assert_eq!(c.theta_friction().fixed_rows::<12>(60).norm(), 0.0);
    // all seven frames; {0} is the base
    let f = c.forward_kinematics(&Vec6::zeros()).unwrap();
    assert_eq!(f.len(), 7);
    assert_eq!(f[0].r, Mat3::identity());
    assert!((f[1].t - Vec3::new(0.0, 0.0, 0.089159)).norm() < 1e-15);
}

#[test]
fn ur5_link_parameters_follow_method_8() {
    let t = Chain::ur5().theta();
    // link 2: m = 8.393, c = (0.2125, 0, 0.11336), cylinder r = 0.054, L = 0.425 along x
    let (m, cx, cz, r, l) = (8.393, 0.2125, 0.11336, 0.054, 0.425);
    let b = t.fixed_rows::<10>(10);
    assert!((b[0] - m).abs() < 1e-15);
    assert!((b[1] - m * cx).abs() < 1e-15 && b[2] == 0.0 && (b[3] - m * cz).abs() < 1e-15);
    let ixx = m * r * r / 2.0 + m * cz * cz;
    let iyy = m * (3.0 * r * r + l * l) / 12.0 + m * (cx * cx + cz * cz);
    let ixz = -m * cx * cz;
    assert!((b[4] - ixx).abs() < 1e-14, "Ixx {}", b[4]);
    assert!((b[6] - iyy).abs() < 1e-14, "Iyy {}", b[6]);
    assert!((b[7] - ixz).abs() < 1e-14, "Ixz {}", b[7]);
    assert!(b[5] == 0.0 && b[8] == 0.0);
}

#[test]
fn theta_round_trips_and_validates() {
    let c = chain(1);
    let c2 = c.with_theta_friction(&c.theta_friction()).unwrap();
    assert!((c2.theta_friction() - c.theta_friction()).norm() < 1e-12);
    let mut t = c.theta();
    t[20] = -1.0; // link 3 mass
    assert_eq!(
        c.with_theta(&t).unwrap_err(),
        Error::NegativeMass {
            link: 3,
            mass: -1.0
        }
    );
    let mut t = c.theta();
    t[44] = -1.0; // link 5 Ixx about its origin: not a physical body
    assert_eq!(
        c.with_theta(&t).unwrap_err(),
        Error::InvalidInertia { link: 5 }
    );
    // a perturbed plant is still a chain
    let t = c.theta() * 1.2;
    assert!(c.with_theta(&t).is_ok());
}

#[test]
fn construction_errors_are_typed() {
    let mut p = other_params();
    p.links[1].mass = -2.0;
    assert_eq!(
        Chain::new(&p).unwrap_err(),
        Error::NegativeMass {
            link: 2,
            mass: -2.0
        }
    );
    let mut p = other_params();
    p.links[3].inertia_com = Mat3::from_diagonal(&Vec3::new(0.1, 0.1, 0.3));
    assert_eq!(
        Chain::new(&p).unwrap_err(),
        Error::InvalidInertia { link: 4 }
    );
    let mut p = other_params();
    p.links[0].inertia_com[(0, 1)] += 0.01;
    assert_eq!(
        Chain::new(&p).unwrap_err(),
        Error::InvalidInertia { link: 1 }
    );
    let mut p = other_params();
    p.dh[2].alpha = f64::NAN;
    assert_eq!(Chain::new(&p).unwrap_err(), Error::NonFinite);
    let mut p = other_params();
    p.gravity.y = f64::INFINITY;
    assert_eq!(Chain::new(&p).unwrap_err(), Error::NonFinite);
    let mut p = other_params();
    p.limits.torque[5] = 0.0;
    assert_eq!(Chain::new(&p).unwrap_err(), Error::InvalidParameter);
    let mut p = other_params();
    p.friction.coulomb[0] = -0.1;
    assert_eq!(Chain::new(&p).unwrap_err(), Error::InvalidParameter);
    let c = Chain::ur5();
    assert_eq!(
        c.with_gravity(&Vec3::new(f64::NAN, 0.0, 0.0)).unwrap_err(),
        Error::NonFinite
    );
}

#[test]
fn ur5_singularities_of_method_7() {
    let c = Chain::ur5();
    // wrist (q5 = 0) and elbow (q3 = 0) singularities: det J = 0 and cond J huge
    for q in [
        v6([0.3, -1.0, 1.2, 0.4, 0.0, 0.5]),
        v6([0.3, -1.0, 0.0, 0.4, 1.0, 0.5]),
    ] {
        assert!(ur5::det_jacobian(&q).abs() < 1e-15);
        assert!(c.jacobian(&q).unwrap().determinant().abs() < 1e-12);
        assert!(c.jacobian_cond(&q).unwrap() > 1e12);
    }
    let q = v6([0.3, -1.0, 1.2, 0.4, 1.0, 0.5]);
    assert!(c.jacobian_cond(&q).unwrap() < 1e3);
}

#[test]
fn gravity_switch_and_zero_gravity() {
    let c = chain(1);
    let q = v6([0.2, 0.4, -0.3, 1.0, 0.5, -0.8]);
    let qd = v6([0.5, -0.4, 0.3, 1.0, -1.5, 2.0]);
    let qdd = v6([1.0, -2.0, 0.5, 3.0, -1.0, 0.7]);
    let on = c.rnea(&q, &qd, &qdd, Gravity::On).unwrap();
    let off = c.rnea(&q, &qd, &qdd, Gravity::Off).unwrap();
    assert!((on - off - c.gravity(&q).unwrap()).norm() < 1e-12);
    let c0 = c.with_gravity(&Vec3::zeros()).unwrap();
    assert!(c0.gravity(&q).unwrap().norm() == 0.0);
    assert!((c0.rnea(&q, &qd, &qdd, Gravity::On).unwrap() - off).norm() < 1e-12);
    // M qddot + C qdot + g in matrix form
    let mat = c.mass_matrix(&q).unwrap() * qdd
        + c.coriolis_matrix(&q, &qd).unwrap() * qd
        + c.gravity(&q).unwrap();
    assert!((mat - on).norm() < 1e-11 * on.norm());
}

/// Deterministic pseudo-random numbers in [-1, 1) (no extra dependency).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec(&mut self, scale: f64) -> Vec6 {
        Vec6::from_fn(|_, _| self.next() * scale)
    }
}

#[test]
fn measured_agreements() {
    // Worst cases over a deterministic sample, reported in the closing note.
    let mut rng = Lcg(12345);
    for ch in 0..2 {
        let c = chain(ch);
        let mut w = [0.0f64; 12];
        for _ in 0..200 {
            let (q, qd, qr, qdd) = (rng.vec(PI), rng.vec(PI), rng.vec(PI), rng.vec(10.0));
            let vals = [
                jacobian_fd_error(&c, &q),
                jdot_fd_error(&c, &q, &qd),
                skew_residual(&c, &q, &qd),
                christoffel_error(&c, &q, &qd),
                regressor_residual(&c, &q, &qd, &qdd).0,
                regressor_residual(&c, &q, &qd, &qdd).1,
                regressor_general_residual(&c, &q, &qd, &qr, &qdd),
                forward_dynamics_error(&c, &q, &qd, &qdd),
                gravity_fd_error(&c, &q),
                power_balance_error(&c, &q, &qd, &qdd),
                jacobian_dot_error(&c, &q, &qd).0,
                jacobian_dot_error(&c, &q, &qd).1,
            ];
            for (a, b) in w.iter_mut().zip(vals) {
                *a = a.max(b);
            }
        }
        eprintln!(
            "chain {ch}: J vs FD(FK) {:.1e} abs | Jdot qdot vs FD {:.1e} rel | Mdot-2C skew {:.1e} rel \
             | C vs Christoffel(FD M) {:.1e} rel | Y Theta vs RNEA {:.1e} / with friction {:.1e} \
             | Y general vs M,C,g {:.1e} | FD inverts RNEA {:.1e} | g vs dU/dq {:.1e} \
             | power balance {:.1e} | Jdot vs FD {:.1e} rel | Jdot qdot vs jdot_qdot {:.1e}",
            w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11]
        );
        assert!(w[0] < 1e-8 && w[1] < 1e-7 && w[2] < 1e-7 && w[3] < 1e-7);
        assert!(w[4] < 1e-12 && w[5] < 1e-12 && w[6] < 1e-12 && w[7] < 1e-9);
        assert!(w[8] < 1e-8 && w[9] < 1e-6 && w[10] < 1e-7 && w[11] < 1e-12);
        // M conditioning over the sample
        let mut worst_cond: f64 = 0.0;
        for _ in 0..200 {
            let e = c.mass_matrix(&rng.vec(PI)).unwrap().symmetric_eigenvalues();
            worst_cond = worst_cond.max(e.max() / e.min());
        }
        eprintln!("chain {ch}: worst cond M(q) over 200 samples {worst_cond:.1e}");
    }
}

#[test]
fn rk4_energy_is_conserved() {
    // Unforced, frictionless: E = T + U is constant. 1 kHz RK4 for 2 s.
    let mut rng = Lcg(777);
    for ch in [0usize, 2] {
        let c = chain(ch);
        let mut worst: f64 = 0.0;
        for _ in 0..3 {
            let (q, qd) = (rng.vec(PI), rng.vec(1.5));
            worst = worst.max(rk4_energy_drift(&c, &q, &qd));
        }
        eprintln!("chain {ch}: RK4 1 kHz 2 s energy drift max|dE| / max T = {worst:.1e}");
        assert!(worst < 1e-5, "chain {ch}: {worst:e}");
    }
}

#[test]
fn regressor_timing() {
    // Ad hoc, not asserted; meaningful with `cargo test --release -- --nocapture`.
    let c = Chain::ur5();
    let mut rng = Lcg(1);
    let inputs: Vec<[Vec6; 4]> = (0..64)
        .map(|_| [rng.vec(PI), rng.vec(PI), rng.vec(PI), rng.vec(10.0)])
        .collect();
    let n = 20_000;
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for k in 0..n {
        let [q, qd, qr, qrr] = &inputs[k % inputs.len()];
        let y: SMatrix<f64, 6, 72> =
            std::hint::black_box(c.regressor_friction(q, qd, qr, qrr).unwrap());
        acc += y[(0, 0)];
    }
    let per = t0.elapsed().as_secs_f64() / n as f64;
    let t1 = std::time::Instant::now();
    for k in 0..n {
        let [q, qd, _, qrr] = &inputs[k % inputs.len()];
        acc += std::hint::black_box(c.rnea(q, qd, qrr, Gravity::On).unwrap())[0];
    }
    let per_rnea = t1.elapsed().as_secs_f64() / n as f64;
    let t2 = std::time::Instant::now();
    for k in 0..n {
        let [q, qd, _, tau] = &inputs[k % inputs.len()];
        acc += std::hint::black_box(c.forward_dynamics(q, qd, tau).unwrap())[0];
    }
    let per_fd = t2.elapsed().as_secs_f64() / n as f64;
    let t3 = std::time::Instant::now();
    for k in 0..n {
        let [q, qd, _, _] = &inputs[k % inputs.len()];
        let m: Matrix6<f64> = std::hint::black_box(c.coriolis_matrix(q, qd).unwrap());
        acc += m[(0, 0)];
    }
    let per_c = t3.elapsed().as_secs_f64() / n as f64;
    eprintln!(
        "regressor 6x72: {:.2} us | rnea: {:.3} us | forward dynamics: {:.2} us | C matrix: {:.2} us ({acc:.1e})",
        per * 1e6,
        per_rnea * 1e6,
        per_fd * 1e6,
        per_c * 1e6
    );
}
