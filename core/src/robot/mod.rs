//! The robot model (docs/method.md §7, §8; paper eqs 17-20): an `N`-joint serial chain
//! ([`Chain<N>`], `N = 6` by default) with standard DH parameters or general revolute/prismatic
//! joints, 10 inertial parameters and viscous/Coulomb friction per joint.
//!
//! **Joint count.** Kinematics and dynamics are generic in `N` (fixed-size `SVector<f64, N>`
//! joint vectors, `6 x N` Jacobians, `N x N` mass matrices, no heap); the Slotine-Li regressor
//! and the parameter vectors `Theta` (`10 N` entries) exist for `N = 6` only, since stable Rust
//! cannot write `10 N` as an array length. `Chain` without a parameter is `Chain<6>`, so every
//! 6-joint caller is unchanged.
//!
//! **Frames.** The base frame b is DH frame {0}; link i moves with DH frame {i}; the flange is DH
//! frame {6}. `A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` maps {i} to {i-1} ([`dh`]).
//! Everything returned is in the base frame b unless stated; inertial parameters are in the
//! frame of their link.
//!
//! **Units.** Joint angles rad, speeds rad/s, accelerations rad/s^2, torques N m, lengths m,
//! masses kg, inertias kg m^2, gravity m/s^2.
//!
//! **What is here.**
//! * [`kinematics`]: all link frames, the flange's geometric Jacobian (linear rows first), its
//!   derivative `Jdot` and `Jdot qdot`.
//! * [`dynamics`]: the recursive Newton-Euler inverse dynamics of docs/method.md §7, `M(q)`, the
//!   Christoffel `C(q, qdot)`, `g(q)`, friction, energies and forward dynamics (Cholesky).
//! * [`regressor`]: the Slotine-Li regressor `Y_r(q, qdot, qdot_r, qddot_r)` (6 x 60, or 6 x 72
//!   with friction) and the parameter vector `Theta` in the order of docs/method.md §7.
//! * [`ur5`]: the UR5 constants of docs/method.md §8.
//!
//! The chain accepts any arm's parameters. Nothing allocates; bad numbers give [`Error`].

pub mod dh;
pub mod dynamics;
pub mod inertia;
pub mod kinematics;
pub mod placement;
pub mod regressor;
pub mod ur5;

pub use dh::{DhJoint, Joint, JointKind};
pub use dynamics::Gravity;
pub use inertia::{CylinderAxis, InertialParams, LinkInertia, PARAMS_PER_LINK};
pub use regressor::{
    N_FRICTION, N_RIGID, N_WITH_FRICTION, Regressor, RegressorFriction, RegressorTerms, Theta,
    ThetaFriction,
};

use crate::Vec3;
use crate::error::{Error, Result, finite};
use crate::pose::Pose;
use dh::JointConst;
use nalgebra::{ArrayStorage, SMatrix, SVector};

pub use kinematics::LinkFrames;

/// Number of joints of the default [`Chain`] (`Chain<6>`, the UR arms and everything of the
/// 6-joint controllers).
pub const JOINTS: usize = 6;

/// The most joints the shipped descriptions use (the 7-joint Franka Panda); the chain itself
/// accepts any `N >= 1`.
pub const MAX_JOINTS: usize = 7;

/// An `N`-vector of joint quantities (rad or m, rad/s, N m, ... per joint).
pub type JointVec<const N: usize> = SVector<f64, N>;

/// A `6 x N` geometric Jacobian (linear rows first).
pub type Jacobian<const N: usize> = SMatrix<f64, 6, N>;

/// An `N x N` joint-space matrix (mass matrix, Coriolis matrix).
pub type JointMat<const N: usize> = SMatrix<f64, N, N>;

/// An `N`-vector with every entry `v` (usable in constants).
pub const fn filled<const N: usize>(v: f64) -> JointVec<N> {
    SVector::from_array_storage(ArrayStorage([[v; N]; 1]))
}

/// The Coulomb smoothing speed `eps` of `Fc tanh(qdot/eps)`, rad/s (docs/method.md §7).
pub const COULOMB_EPS: f64 = 0.01;

/// Standard gravity in the base frame b, m/s^2 (docs/method.md §8): `(0, 0, -9.81)`.
pub const STANDARD_GRAVITY: Vec3 = Vec3::new(0.0, 0.0, -9.81);

/// Joint friction (docs/method.md §7): torque `Fv qdot + Fc tanh(qdot/0.01)` per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction<const N: usize = JOINTS> {
    /// Viscous coefficients `Fv`, N m s/rad (`>= 0`).
    pub viscous: JointVec<N>,
    /// Coulomb levels `Fc`, N m (`>= 0`).
    pub coulomb: JointVec<N>,
}

impl<const N: usize> Friction<N> {
    /// No friction (the §8 default).
    pub const ZERO: Friction<N> = Friction {
        viscous: filled(0.0),
        coulomb: filled(0.0),
    };
}

/// Joint limits (docs/method.md §8). Informational for the model; controllers clamp to them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits<const N: usize = JOINTS> {
    /// Torque limits `|tau_i| <= torque_i`, N m (`> 0`).
    pub torque: JointVec<N>,
    /// Speed limits `|qdot_i| <= speed_i`, rad/s (`> 0`).
    pub speed: JointVec<N>,
}

/// Joint position limits `min_i <= q_i <= max_i` (rad for revolute, m for prismatic joints);
/// `min_i < max_i`, infinite bounds allowed (an unlimited joint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionLimits<const N: usize = JOINTS> {
    /// Lower bounds.
    pub min: JointVec<N>,
    /// Upper bounds.
    pub max: JointVec<N>,
}

impl<const N: usize> PositionLimits<N> {
    /// No position limits (`-inf..inf` on every joint).
    pub const UNLIMITED: PositionLimits<N> = PositionLimits {
        min: filled(f64::NEG_INFINITY),
        max: filled(f64::INFINITY),
    };
}

/// Everything that defines a [`Chain`], in the form a datasheet gives it (docs/method.md §7, §8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainParams<const N: usize = JOINTS> {
    /// Standard DH parameters of joints 1..N.
    pub dh: [DhJoint; N],
    /// Mass properties of links 1..N, each in its DH frame {i}.
    pub links: [LinkInertia; N],
    /// Joint friction.
    pub friction: Friction<N>,
    /// Gravity in the base frame b, m/s^2 (default [`STANDARD_GRAVITY`]).
    pub gravity: Vec3,
    /// Joint torque and speed limits.
    pub limits: JointLimits<N>,
}

/// A validated `N`-joint serial chain (`N = 6` by default; docs/method.md §7, §8): standard-DH revolute joints, or
/// general revolute/prismatic [`Joint`]s behind a constant base transform ([`Chain::from_joints`]).
///
/// Built by [`Chain::new`] from a [`ChainParams`], by [`Chain::from_inertial`] from 10-parameter
/// links, by [`Chain::from_joints`] (what the URDF/DH-file readers of vcc-arm produce) or by
/// [`Chain::ur5`]. Immutable; [`Chain::with_theta`] makes a copy with other
/// parameters (for example a perturbed plant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain<const N: usize = JOINTS> {
    dh: [DhJoint; N],
    joints: [JointConst; N],
    body: [InertialParams; N],
    friction: Friction<N>,
    gravity: Vec3,
    limits: JointLimits<N>,
    /// `T_b0`: DH/joint frame {0} in the base frame b (identity for DH chains).
    base: Pose,
    /// `base` is exactly the identity (the DH fast path skips it).
    base_identity: bool,
    position: PositionLimits<N>,
}

impl<const N: usize> Chain<N> {
    /// Validates and builds a chain. Errors: [`Error::NonFinite`] for any non-finite number,
    /// [`Error::NegativeMass`] / [`Error::InvalidInertia`] for an unphysical link (see
    /// [`InertialParams::from_link`]), [`Error::InvalidParameter`] for negative friction or
    /// non-positive limits.
    pub fn new(p: &ChainParams<N>) -> Result<Self> {
        let mut body = [InertialParams::ZERO; N];
        for (k, (b, l)) in body.iter_mut().zip(p.links.iter()).enumerate() {
            *b = InertialParams::from_link(l, link_number(k))?;
        }
        Self::from_inertial(&p.dh, &body, &p.friction, &p.gravity, &p.limits)
    }

    /// Builds a chain from already validated 10-parameter links (about each {i} origin).
    /// Errors as [`Chain::new`].
    pub fn from_inertial(
        dh: &[DhJoint; N],
        body: &[InertialParams; N],
        friction: &Friction<N>,
        gravity: &Vec3,
        limits: &JointLimits<N>,
    ) -> Result<Self> {
        if !dh.iter().all(DhJoint::is_finite) {
            return Err(Error::NonFinite);
        }
        finite(gravity)?;
        for v in [
            &friction.viscous,
            &friction.coulomb,
            &limits.torque,
            &limits.speed,
        ] {
            finite(v)?;
        }
        if friction
            .viscous
            .iter()
            .chain(friction.coulomb.iter())
            .any(|x| *x < 0.0)
            || limits
                .torque
                .iter()
                .chain(limits.speed.iter())
                .any(|x| *x <= 0.0)
        {
            return Err(Error::InvalidParameter);
        }
        Ok(Self::build(dh, body, friction, gravity, limits))
    }

    /// The constructor proper, without validation.
    pub(crate) fn build(
        dh: &[DhJoint; N],
        body: &[InertialParams; N],
        friction: &Friction<N>,
        gravity: &Vec3,
        limits: &JointLimits<N>,
    ) -> Self {
        let mut joints = [JointConst::from_dh(&DhJoint::new(0.0, 0.0, 0.0, 0.0)); N];
        for (c, d) in joints.iter_mut().zip(dh.iter()) {
            *c = JointConst::from_dh(d);
        }
        Self {
            dh: *dh,
            joints,
            body: *body,
            friction: *friction,
            gravity: *gravity,
            limits: *limits,
            base: Pose::IDENTITY,
            base_identity: true,
            position: PositionLimits::UNLIMITED,
        }
    }

    /// Builds a chain of general joints (docs/method.md §7 with `T_{i-1,i} = M(q_i) F_i`, see
    /// [`Joint`]): `base` is `T_b0` (frame {0}, whose z axis is joint 1's axis, in the base frame
    /// b), `body` the 10-parameter links about each {i} origin in {i} axes, `position` the joint
    /// ranges. The flange is frame {N}. Errors as [`Chain::from_inertial`], plus
    /// [`Error::InvalidParameter`] for `min >= max` or NaN in a position limit and
    /// [`Error::NonFinite`] for a non-finite joint or base; the base rotation is checked by
    /// [`Pose::new`]. [`Chain::dh`] of such a chain is all zeros (there is no DH table).
    pub fn from_joints(
        base: &Pose,
        joints: &[Joint; N],
        body: &[InertialParams; N],
        friction: &Friction<N>,
        gravity: &Vec3,
        limits: &JointLimits<N>,
        position: &PositionLimits<N>,
    ) -> Result<Self> {
        if !joints.iter().all(Joint::is_finite) {
            return Err(Error::NonFinite);
        }
        let base = Pose::new(base.r, base.t)?;
        for j in joints.iter() {
            Pose::new(j.fixed.r, j.fixed.t)?;
        }
        let zero = [DhJoint::new(0.0, 0.0, 0.0, 0.0); N];
        let mut c = Self::from_inertial(&zero, body, friction, gravity, limits)?;
        for (c, j) in c.joints.iter_mut().zip(joints.iter()) {
            *c = JointConst::from_joint(j, None);
        }
        c.base_identity = base == Pose::IDENTITY;
        c.base = base;
        c.with_position_limits(position)
    }

    /// A copy with other joint position limits. [`Error::InvalidParameter`] unless
    /// `min_i < max_i` for every joint (NaN rejected).
    pub fn with_position_limits(&self, position: &PositionLimits<N>) -> Result<Self> {
        if position
            .min
            .iter()
            .zip(position.max.iter())
            .any(|(lo, hi)| !(lo < hi))
        {
            return Err(Error::InvalidParameter);
        }
        Ok(Self {
            position: *position,
            ..*self
        })
    }

    /// Joint position limits (rad or m; [`PositionLimits::UNLIMITED`] unless set).
    pub fn position_limits(&self) -> &PositionLimits<N> {
        &self.position
    }

    /// `T_b0`: frame {0} in the base frame b (identity for DH chains).
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// The kind of each joint.
    pub fn joint_kinds(&self) -> [JointKind; N] {
        let mut k = [JointKind::Revolute; N];
        for (o, j) in k.iter_mut().zip(self.joints.iter()) {
            *o = j.kind;
        }
        k
    }

    /// A copy with another gravity vector (m/s^2, base frame b), e.g. zero for a space arm.
    pub fn with_gravity(&self, gravity: &Vec3) -> Result<Self> {
        finite(gravity)?;
        Ok(Self {
            gravity: *gravity,
            ..*self
        })
    }

    /// The DH table.
    pub fn dh(&self) -> &[DhJoint; N] {
        &self.dh
    }

    /// The 10-parameter form of each link (about the {i} origin, {i} axes).
    pub fn inertial(&self) -> &[InertialParams; N] {
        &self.body
    }

    /// Joint friction coefficients.
    pub fn friction_params(&self) -> &Friction<N> {
        &self.friction
    }

    /// Gravity in the base frame b, m/s^2.
    pub fn gravity_vector(&self) -> Vec3 {
        self.gravity
    }

    /// Joint torque (N m) and speed (rad/s) limits.
    pub fn limits(&self) -> &JointLimits<N> {
        &self.limits
    }

    /// The number of joints `N`.
    pub const fn dof(&self) -> usize {
        N
    }
}

impl Chain<JOINTS> {
    /// A copy with the 60 rigid-body parameters `theta` (docs/method.md §7 order, see
    /// [`Chain::theta`]); each link is validated by [`InertialParams::from_vector`].
    pub fn with_theta(&self, theta: &Theta) -> Result<Self> {
        let mut body = [InertialParams::ZERO; JOINTS];
        for (k, b) in body.iter_mut().enumerate() {
            let v = theta
                .fixed_rows::<PARAMS_PER_LINK>(PARAMS_PER_LINK * k)
                .into_owned();
            *b = InertialParams::from_vector(&v, link_number(k))?;
        }
        Ok(Self { body, ..*self })
    }

    /// A copy with the 72 parameters `[rigid body (60); Fv_1..6; Fc_1..6]` (docs/method.md §7).
    /// Errors as [`Chain::with_theta`]; negative friction is [`Error::InvalidParameter`].
    pub fn with_theta_friction(&self, theta: &ThetaFriction) -> Result<Self> {
        let rigid = theta.fixed_rows::<N_RIGID>(0).into_owned();
        let fv = theta.fixed_rows::<JOINTS>(N_RIGID).into_owned();
        let fc = theta.fixed_rows::<JOINTS>(N_RIGID + JOINTS).into_owned();
        let c = self.with_theta(&rigid)?;
        let friction = Friction {
            viscous: fv,
            coulomb: fc,
        };
        // validates the friction (the DH table passed is not used)
        Self::from_inertial(&c.dh, &c.body, &friction, &c.gravity, &c.limits)?;
        Ok(Self { friction, ..c })
    }
}

/// 1-based DH link number of array index `k` (for error labels).
fn link_number(k: usize) -> u8 {
    u8::try_from(k + 1).unwrap_or(u8::MAX)
}
