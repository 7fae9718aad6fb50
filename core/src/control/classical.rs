//! The classical stereo IBVS baseline in joint space for a velocity-controlled arm
//! (docs/method.md §5, §7 "velocity output"): the 16-feature law of the kinematic simulator,
//! `u = -K pinv(L_hat) (s - s_d)` with `L_hat` the mean of the current and desired interaction
//! matrices (the paper's variant), gives the marker's object twist `u = [v_o; w]` (m/s, rad/s,
//! frame 0), and the arm follows it through the robot's twist map:
//! `qdot_cmd = (Ad J(q))^-1 u`, uniformly scaled so that every `|qdot_i|` is within its limit.
//!
//! It needs no VCC model: the features are the raw corner pixels, so it works on rigs where
//! `J_X` is poorly conditioned or invalid (for example a parallel rig with the default virtual
//! camera). The robot part uses the visual chain's guard ([`Guard`](super::Guard)): the
//! inversion is refused above `max_cond` ([`Error::RobotSingular`]) and damped inside the band.
//! `K = diag(k_p)` per twist channel (1/s); with equal gains it is the paper's scalar `lambda`.

use super::smc::{Command, OutputMode, speed_scale};
use super::visual_chain::VisualChain;
use crate::error::{Error, Result, finite};
use crate::ibvs::LhatVariant;
use crate::linalg::{Lu, cond6};
use crate::marker::StereoObservation;
use crate::servo::{ClassicalDiagnostics, ClassicalLaw4};
use crate::{Mat6, Vec6};

/// What the last successful [`ClassicalJointLaw::step`] computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClassicalJointDiagnostics {
    /// `|s - s_d|` over the 16 feature coordinates, px.
    pub error_norm: f64,
    /// `cond(L_hat)` of the 16 x 6 interaction matrix.
    pub cond_l: f64,
    /// `cond(Ad J(q))` (the Frobenius bound `||A||_F ||A^-1||_F` inside the exact-solve region,
    /// the exact 2-norm value above it).
    pub cond_j: f64,
    /// True if damped least squares was used for the robot part.
    pub damped: bool,
}

/// `qdot_cmd = (Ad J)^-1 (-K pinv(L_hat)(s - s_d))` with the speed scaling (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassicalJointLaw {
    chain: VisualChain,
    law: ClassicalLaw4,
    k_p: Vec6,
    speed_limit: Vec6,
    diag: ClassicalJointDiagnostics,
    /// The last corner pixels and the law's twist and diagnostics for them (the pixels change
    /// with a camera frame, 30 Hz; the law runs at 1 kHz): reused while the pixels are the same
    /// bit for bit, so the result is the same as computing again. Kept only after a successful
    /// step.
    memo: Option<(StereoObservation, Vec6, ClassicalDiagnostics)>,
}

impl ClassicalJointLaw {
    /// A law on `chain` (its rig and robot model; the VCC model is not used) with per-channel
    /// gains `k_p` (1/s, order `v_x, v_y, v_z, w_x, w_y, w_z`), joint speed limits (rad/s) and
    /// the desired corner pixels `desired` (measured, distorted pixels of both cameras).
    ///
    /// Errors: [`Error::InvalidParameter`] / [`Error::NonFinite`] for bad gains or limits; the
    /// errors of [`ClassicalLaw4::from_observation`] for a desired view that cannot be
    /// triangulated.
    pub fn new(
        chain: VisualChain,
        k_p: Vec6,
        speed_limit: Vec6,
        desired: &StereoObservation,
    ) -> Result<Self> {
        finite(&k_p)?;
        finite(&speed_limit)?;
        if !(k_p.iter().all(|k| *k > 0.0) && speed_limit.iter().all(|l| *l > 0.0)) {
            return Err(Error::InvalidParameter);
        }
        let law = Self::law_for(&chain, desired)?;
        Ok(Self {
            chain,
            law,
            k_p,
            speed_limit,
            diag: ClassicalJointDiagnostics::default(),
            memo: None,
        })
    }

    fn law_for(chain: &VisualChain, desired: &StereoObservation) -> Result<ClassicalLaw4> {
        ClassicalLaw4::from_observation(*chain.model().rig(), 1.0, LhatVariant::Mean, desired)
    }

    /// Replaces the desired view (a new servo target); the law is otherwise unchanged. On an
    /// error nothing changes.
    pub fn set_desired(&mut self, desired: &StereoObservation) -> Result<()> {
        self.law = Self::law_for(&self.chain, desired)?;
        self.memo = None;
        Ok(())
    }

    /// The visual chain (rig and robot model).
    pub fn chain(&self) -> &VisualChain {
        &self.chain
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &ClassicalJointDiagnostics {
        &self.diag
    }

    /// One tick from the current corner pixels and joint angles `q` (rad). Errors: those of
    /// [`ClassicalLaw4::step`] (a corner behind a camera, a singular `L_hat`), a non-finite
    /// `q`, [`Error::RobotSingular`] above the guard's `max_cond`; the caller then commands zero.
    pub fn step(&mut self, obs: &StereoObservation, q: &Vec6) -> Result<Command> {
        finite(q)?;
        let (law_twist, d) = match &self.memo {
            Some((o, t, d)) if o == obs => (*t, *d),
            _ => {
                let t = self.law.step(obs)?.to_vec6();
                (t, *self.law.diagnostics())
            }
        };
        let twist = law_twist.component_mul(&self.k_p);
        let a = self.chain.twist_jacobian(q)?;
        let (raw, cond_j, damped) = self.solve_twist(&a, &twist)?;
        finite(&raw)?;
        let s = speed_scale(&raw, &self.speed_limit);
        self.diag = ClassicalJointDiagnostics {
            error_norm: d.error_norm,
            cond_l: d.cond,
            cond_j,
            damped,
        };
        self.memo = Some((*obs, law_twist, d));
        Ok(Command {
            output: OutputMode::Velocity,
            tau: Vec6::zeros(),
            qdot: raw * s,
            torque_saturated: false,
            speed_scale: s,
        })
    }

    /// `cond(Ad J(q))` as [`ClassicalJointLaw::step`] would report it (see
    /// [`ClassicalJointDiagnostics::cond_j`]); [`Error::RobotSingular`] above the guard.
    pub fn conditioning(&self, q: &Vec6) -> Result<f64> {
        finite(q)?;
        let a = self.chain.twist_jacobian(q)?;
        let (_, cond, _) = self.solve_twist(&a, &Vec6::zeros())?;
        Ok(cond)
    }

    /// `A^-1 u` with the guard of the visual chain: the Frobenius bound from the LU decides
    /// the exact solve; above the band the exact 2-norm condition number decides refusal and
    /// damping (`(A^T A + lambda^2 I)^-1 A^T u`).
    fn solve_twist(&self, a: &Mat6, u: &Vec6) -> Result<(Vec6, f64, bool)> {
        let guard = self.chain.options().guard;
        let lu = Lu::<6>::new(a).ok();
        let bound = lu
            .as_ref()
            .map_or(f64::INFINITY, |lu| a.norm() * lu.inverse().norm());
        if let Some(lu) = lu
            && bound <= guard.dls_cond
        {
            return Ok((lu.solve(u), bound, false));
        }
        let cond = cond6(a)?;
        if !(cond <= guard.max_cond) {
            return Err(Error::RobotSingular { cond });
        }
        let lambda_sq = guard.lambda_sq(cond);
        if lambda_sq > 0.0 {
            let damped = Lu::<6>::new(&(a.transpose() * a + Mat6::identity() * lambda_sq))?;
            Ok((damped.solve(&(a.transpose() * u)), cond, true))
        } else {
            Ok((Lu::<6>::new(a)?.solve(u), cond, false))
        }
    }
}
