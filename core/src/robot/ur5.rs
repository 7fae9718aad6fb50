//! The UR5 model of docs/method.md §8: standard DH (zero offsets, UR's `Rz(pi)` base not applied),
//! published masses and CoMs, default solid-cylinder inertias, gravity `(0, 0, -9.81)` m/s^2 in
//! the base frame, torque limits `(150, 150, 150, 28, 28, 28)` N m, speed limits pi rad/s and
//! joint ranges `[-2 pi, 2 pi]` rad, no friction.

use super::{
    Chain, ChainParams, CylinderAxis, DhJoint, Friction, InertialParams, JOINTS, JointLimits,
    LinkInertia, STANDARD_GRAVITY,
};
use crate::control::{SmcConfig, gamma_diag};
use crate::{Vec3, Vec6};
use core::f64::consts::{FRAC_PI_2, PI};

/// DH `d_i`, m.
pub const D: [f64; JOINTS] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
/// DH `a_i`, m.
pub const A: [f64; JOINTS] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
/// DH `alpha_i`, rad.
pub const ALPHA: [f64; JOINTS] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
/// Link masses, kg.
pub const MASS: [f64; JOINTS] = [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879];
/// Link CoMs in their DH frames {i}, m.
pub const COM: [[f64; 3]; JOINTS] = [
    [0.0, -0.02561, 0.00193],
    [0.2125, 0.0, 0.11336],
    [0.15, 0.0, 0.0265],
    [0.0, -0.0018, 0.01634],
    [0.0, -0.0018, 0.01634],
    [0.0, 0.0, -0.001159],
];
/// Default inertia model (docs/method.md §8): solid cylinders `(radius m, length m, axis in {i})`.
pub const CYLINDERS: [(f64, f64, CylinderAxis); JOINTS] = [
    (0.060, 0.150, CylinderAxis::Z),
    (0.054, 0.425, CylinderAxis::X),
    (0.040, 0.39225, CylinderAxis::X),
    (0.045, 0.120, CylinderAxis::Z),
    (0.045, 0.120, CylinderAxis::Z),
    (0.0375, 0.0345, CylinderAxis::Z),
];
/// Joint torque limits, N m.
pub const TORQUE_LIMIT: [f64; JOINTS] = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];
/// Joint speed limit, rad/s (all joints).
pub const SPEED_LIMIT: f64 = PI;
/// Lower joint position limits, rad: the UR5's joint range is `[-2 pi, 2 pi]` on every joint
/// (UR5 user manual, technical specifications: +-360 deg).
pub const POSITION_MIN: [f64; JOINTS] = [-2.0 * PI; JOINTS];
/// Upper joint position limits, rad (see [`POSITION_MIN`]).
pub const POSITION_MAX: [f64; JOINTS] = [2.0 * PI; JOINTS];
/// The flange position at `q = 0`, m, base frame (docs/method.md §8 check value, 5 decimals).
pub const FLANGE_AT_ZERO: [f64; 3] = [-0.81725, -0.19145, -0.00549];

/// The §8 parameters as a [`ChainParams`] (edit and pass to [`Chain::new`] for variants).
pub fn params() -> ChainParams {
    let mut dh = [DhJoint::new(0.0, 0.0, 0.0, 0.0); JOINTS];
    for (j, ((d, a), al)) in dh.iter_mut().zip(D.iter().zip(A.iter()).zip(ALPHA.iter())) {
        *j = DhJoint::new(*d, *a, *al, 0.0);
    }
    let mut links = [LinkInertia::point_mass(0.0, Vec3::zeros()); JOINTS];
    for (l, ((m, c), (r, len, ax))) in links
        .iter_mut()
        .zip(MASS.iter().zip(COM.iter()).zip(CYLINDERS.iter()))
    {
        let [cx, cy, cz] = *c;
        *l = LinkInertia::solid_cylinder(*m, Vec3::new(cx, cy, cz), *r, *len, *ax);
    }
    ChainParams {
        dh,
        links,
        friction: Friction::ZERO,
        gravity: STANDARD_GRAVITY,
        limits: JointLimits {
            torque: Vec6::from(TORQUE_LIMIT),
            speed: Vec6::repeat(SPEED_LIMIT),
        },
    }
}

impl Chain {
    /// The UR5 of docs/method.md §8 (see [`params`]). The constants are valid by construction (a unit
    /// test checks that [`Chain::new`] accepts them), so this cannot fail.
    pub fn ur5() -> Chain {
        let p = params();
        let mut body = [InertialParams::ZERO; JOINTS];
        for (b, l) in body.iter_mut().zip(p.links.iter()) {
            *b = InertialParams::from_com_unchecked(l.mass, &l.com, &l.inertia_com);
        }
        let mut c = Chain::build(&p.dh, &body, &p.friction, &p.gravity, &p.limits);
        c.position = super::PositionLimits {
            min: Vec6::from(POSITION_MIN),
            max: Vec6::from(POSITION_MAX),
        };
        c
    }
}

/// The UR5's closed-form Jacobian determinant (docs/method.md §7), in m^3 (three linear rows):
/// `det J = a2 a3 sin q3 sin q5 (a2 cos q2 + a3 cos(q2+q3) + d5 sin(q2+q3+q4))`.
///
/// It is independent of the reference point and of the frame the Jacobian is expressed in, and
/// vanishes at the elbow (`q3 = 0`), wrist (`q5 = 0`) and shoulder singularities. Only valid for
/// the §8 DH table (a test oracle for [`Chain::jacobian`]).
pub fn det_jacobian(q: &Vec6) -> f64 {
    let (a2, a3, d5) = (A[1], A[2], D[4]);
    let (q2, q3, q4, q5) = (q.y, q.z, q.w, q.a);
    a2 * a3
        * libm::sin(q3)
        * libm::sin(q5)
        * (a2 * libm::cos(q2) + a3 * libm::cos(q2 + q3) + d5 * libm::sin(q2 + q3 + q4))
}

/// The assumed armature (reflected rotor inertia), kg m^2, per joint (an assumption: the order of magnitude of a 101:1 harmonic
/// drive behind the motor sizes of a UR5; UR publishes none; see vcc-sim's `ur5` module).
pub const ARMATURE: [f64; 6] = [0.30, 0.30, 0.15, 0.05, 0.05, 0.05];

/// The tuned SMC gains for the simulated UR5 at 1 kHz: docs/method.md §7's starting gains
/// (`K_p = 4`, `kappa = 20`, `K_1 = 10` 1/s, `K_2 = (5, 5, 5, 0.02, 0.02, 0.02)`,
/// `K_d = diag(40, 40, 20, 5, 5, 5)` N m s/rad, which the armature makes stable) with a faster
/// adaptation: `Gamma = gamma diag(Theta_nom^2 + floor)` with `gamma` = [`TUNED_GAMMA`] = 10 and
/// `floor` = 1e-6 on the rigid-body and [`TUNED_FRICTION_FLOOR`] = 1 on the friction
/// parameters (docs/method.md's `gamma` = 1e-2 learns about 0.3 kg of the 1.7 kg link-2 mismatch in
/// 10 s, and its floor freezes the friction, nominally 0). The UR5 limits and the armature
/// [`ARMATURE`]. The estimate is kept bounded by the leakage [`TUNED_LEAKAGE`] (sigma-modification
/// towards `Theta_nom`, docs/method.md §7.1); the sign projection is off (with it the simulated arm
/// kept 0.056 rad/s on joint 4 after a 3 s regulation: the estimate absorbs unmodelled terms with
/// negative values).
pub fn tuned_smc(nominal: &Chain) -> SmcConfig {
    let mut c = SmcConfig::starting(&nominal.theta_friction(), nominal.limits());
    c.gamma = gamma_diag(
        TUNED_GAMMA,
        &nominal.theta_friction(),
        1e-6,
        TUNED_FRICTION_FLOOR,
    );
    c.armature = Vec6::from(ARMATURE);
    c.leakage = TUNED_LEAKAGE;
    c.project = false; // see above
    c
}

/// The leakage (sigma-modification) rate of the tuned adaptation, 1/s: a 20 s time constant, twice
/// the tracking run, so that what the estimate learns in a run is kept while a drift without
/// excitation is bounded.
pub const TUNED_LEAKAGE: f64 = 0.05;

/// `gamma` of the tuned adaptation gain.
pub const TUNED_GAMMA: f64 = 10.0;
/// The floor of `Gamma` on the friction parameters (tuned).
pub const TUNED_FRICTION_FLOOR: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::Lu;

    #[test]
    fn validated_constructor_accepts_the_constants() {
        let c = Chain::new(&params()).unwrap();
        let u = Chain::ur5();
        assert!((c.theta() - u.theta()).norm() < 1e-15);
        assert_eq!(c.dh(), u.dh());
    }

    #[test]
    fn closed_form_determinant() {
        let c = Chain::ur5();
        for q in [
            Vec6::new(0.3, -1.1, 0.9, 0.2, 0.7, -0.4),
            Vec6::new(-2.0, 0.4, -1.7, 2.5, -1.2, 3.0),
        ] {
            let det = Lu::new(&c.jacobian(&q).unwrap()).unwrap().determinant();
            let cf = det_jacobian(&q);
            assert!((det - cf).abs() < 1e-12, "{det} vs {cf}");
        }
    }
}
