//! The kinematic visual law in joint space for a velocity-controlled arm (docs/method.md §6, §7
//! "velocity output"): `qdot_cmd = J_s^-1 (dW_sd - K_p e)`, uniformly scaled so that every
//! `|qdot_i|` is within its limit. It is the [`SmcController`](super::SmcController) in velocity
//! mode with `K_1 = K_2 = 0` once `S_sd` has decayed (a test checks it).

use super::smc::{Command, OutputMode, speed_scale};
use super::visual_chain::{VisualChain, VisualMeasurement, VisualReference};
use crate::error::{Error, Result, finite};
use crate::vcc::MarkerFeatures;
use crate::{Vec3, Vec6};

/// What the last successful [`KinematicLaw::step`] computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KinematicDiagnostics {
    /// The visual error `e` (px, rad).
    pub e: Vec6,
    /// `X_s(o)`, px.
    pub xs: Vec3,
    /// `cond(J(q))`.
    pub cond_j: f64,
    /// `cond(J_X(p_o))`.
    pub cond_jx: f64,
    /// True if damped least squares was used.
    pub damped: bool,
}

/// `qdot_cmd = J_s^-1 (dW_sd - K_p e)` with the speed scaling (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicLaw {
    chain: VisualChain,
    k_p: Vec6,
    speed_limit: Vec6,
    diag: KinematicDiagnostics,
    /// The last measurement and the features and reference it was made from: they change with a
    /// camera frame or a target (30 Hz), the law runs every tick (1 kHz), so the measurement
    /// (triangulations, `J_X` and its checks, the visual frame) is made once per frame. Kept only
    /// after a successful step.
    memo: Option<(MarkerFeatures, VisualReference, VisualMeasurement)>,
}

impl KinematicLaw {
    /// A law with gain `k_p` (1/s per visual channel) and joint speed limits (rad/s).
    pub fn new(chain: VisualChain, k_p: Vec6, speed_limit: Vec6) -> Result<Self> {
        finite(&k_p)?;
        finite(&speed_limit)?;
        if !(k_p.iter().all(|k| *k > 0.0) && speed_limit.iter().all(|l| *l > 0.0)) {
            return Err(Error::InvalidParameter);
        }
        Ok(Self {
            chain,
            k_p,
            speed_limit,
            diag: KinematicDiagnostics::default(),
            memo: None,
        })
    }

    /// The visual chain.
    pub fn chain(&self) -> &VisualChain {
        &self.chain
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &KinematicDiagnostics {
        &self.diag
    }

    /// One tick from the current features, joint angles `q` (rad) and the reference. Errors as
    /// [`VisualChain::measure`] and [`VisualChain::factor`]; the caller then commands zero.
    ///
    /// The measurement is remembered: with the same features and reference as the last
    /// successful measurement (bit for bit) it is reused, so the result is the same as measuring
    /// again.
    pub fn step(
        &mut self,
        features: &MarkerFeatures,
        q: &Vec6,
        reference: &VisualReference,
    ) -> Result<Command> {
        finite(q)?;
        finite(&reference.dw)?;
        let m = match &self.memo {
            Some((f, r, m)) if f == features && r == reference => *m,
            _ => self.chain.measure(features, reference)?,
        };
        let fac = self.chain.factor_with(q, &m.j_x)?;
        let raw = fac.solve(&(reference.dw - self.k_p.component_mul(&m.e)));
        finite(&raw)?;
        let s = speed_scale(&raw, &self.speed_limit);
        self.diag = KinematicDiagnostics {
            e: m.e,
            xs: m.xs,
            cond_j: fac.cond_j(),
            cond_jx: m.cond_jx,
            damped: fac.damped(),
        };
        self.memo = Some((*features, *reference, m));
        Ok(Command {
            output: OutputMode::Velocity,
            tau: Vec6::zeros(),
            qdot: raw * s,
            torque_saturated: false,
            speed_scale: s,
        })
    }
}
