//! Joint-velocity PI with gravity feed-forward: what a robot driver's velocity loop does, here
//! as torques, so that a torque-controlled arm can follow a joint-velocity command (for example
//! the bounded-deceleration ramp to standstill of a hold) without leaving torque mode.
//!
//! Per joint `i`, with `e = qdot_cmd - qdot` (rad/s) and its integral `E` (rad: the position
//! error against the integrated command, so the arm also holds its position at rest):
//!
//! `tau_i = g_i(q) + m_i (w e_i + (w^2 / 4) E_i)`, clamped to `|tau_i| <= tau_max_i`,
//!
//! with `g(q)` the gravity torques of the nominal model (N m, docs/method.md §7), `m_i` the diagonal of
//! the nominal mass matrix plus the reflected rotor inertia (`armature`, kg m^2) and `w` the loop
//! bandwidth (rad/s; the gains give a critically damped double pole at `w/2` per joint for a
//! decoupled, exactly modelled joint). Model errors (a heavier payload) leave no steady-state
//! position error: the integral takes them up.

use crate::Vec6;
use crate::error::{Error, Result, finite};
use crate::robot::Chain;

/// The state of one joint-velocity PI loop (all six joints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointVelocityPi {
    nominal: Chain,
    armature: Vec6,
    torque_limit: Vec6,
    bandwidth: f64,
    integral: Vec6,
    clamped: bool,
}

impl JointVelocityPi {
    /// A loop on the nominal model with reflected rotor inertias `armature` (kg m^2, >= 0) and
    /// bandwidth `bandwidth` (rad/s, > 0); the torque limits are the chain's.
    /// [`Error::InvalidParameter`] for a bad bandwidth or armature.
    pub fn new(nominal: Chain, armature: Vec6, bandwidth: f64) -> Result<Self> {
        if !(bandwidth.is_finite() && bandwidth > 0.0) {
            // joint velocity loop bandwidth (rad/s, > 0)
            return Err(Error::InvalidParameter);
        }
        if !armature.iter().all(|a| a.is_finite() && *a >= 0.0) {
            // armature (kg m^2, finite, >= 0)
            return Err(Error::InvalidParameter);
        }
        Ok(Self {
            torque_limit: nominal.limits().torque,
            nominal,
            armature,
            bandwidth,
            integral: Vec6::zeros(),
            clamped: false,
        })
    }

    /// With other torque limits (N m, > 0 each).
    pub fn with_torque_limit(mut self, limit: Vec6) -> Result<Self> {
        if !limit.iter().all(|l| l.is_finite() && *l > 0.0) {
            // torque limit (N m, finite, > 0)
            return Err(Error::InvalidParameter);
        }
        self.torque_limit = limit;
        Ok(self)
    }

    /// Clears the integral (start of a new command sequence).
    pub fn reset(&mut self) {
        self.integral = Vec6::zeros();
        self.clamped = false;
    }

    /// The torques (N m) for one tick of `dt` s at joint state `(q, qdot)` (rad, rad/s) and
    /// command `qdot_cmd` (rad/s). Non-finite inputs are an error and leave the state unchanged.
    pub fn torque(&mut self, q: &Vec6, qdot: &Vec6, qdot_cmd: &Vec6, dt: f64) -> Result<Vec6> {
        finite(q)?;
        finite(qdot)?;
        finite(qdot_cmd)?;
        if !(dt.is_finite() && dt > 0.0) {
            // time step (s, > 0)
            return Err(Error::InvalidParameter);
        }
        let w = self.bandwidth;
        let err = qdot_cmd - qdot;
        let integral = self.integral + err * dt;
        let m = self.nominal.mass_matrix(q)?.diagonal() + self.armature;
        let fb = (err * w + integral * (w * w / 4.0)).component_mul(&m);
        let raw = self.nominal.gravity(q)? + fb;
        let tau = raw.zip_map(&self.torque_limit, |t, l| t.clamp(-l, l));
        finite(&tau)?;
        self.integral = integral;
        self.clamped = tau != raw;
        Ok(tau)
    }

    /// True if the last [`JointVelocityPi::torque`] clamped a torque to its limit.
    pub fn clamped(&self) -> bool {
        self.clamped
    }

    /// The integrated velocity error (rad).
    pub fn integral(&self) -> &Vec6 {
        &self.integral
    }
}
