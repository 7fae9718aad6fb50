//! The one list of the arm controllers and the one place that builds them, used by the
//! real-time loop (`vcc-rt`), the simulators and the benchmarks.
//!
//! | kind | law | output | needs |
//! |---|---|---|---|
//! | [`ControllerKind::Kinematic`] | `qdot = J_s^-1 (dW_sd - K_p e)` (docs/method.md §6, §7) | joint velocities | VCC features |
//! | [`ControllerKind::Classical`] | `qdot = (Ad J)^-1 (-K pinv(L_hat)(s - s_d))` (§5) | joint velocities | corner pixels |
//! | [`ControllerKind::Smc`] | adaptive second-order sliding mode (eqs 17-20, §7) | joint torques | VCC features, joint speeds |
//! | [`ControllerKind::SmcVelocity`] | the same with velocity output `qdot_r` | joint velocities | VCC features, joint speeds |
//!
//! [`Controller::step`] takes one [`ControlInputs`] for every kind: the VCC features (computed
//! once per accepted camera frame by the caller), the raw corner pixels, the joint state and the
//! reference. Nothing allocates; every error is returned.

use super::classical::ClassicalJointLaw;
use super::kinematic::KinematicLaw;
use super::smc::{Command, OutputMode, SmcConfig, SmcController, SmcInputs};
use super::visual_chain::{VisualChain, VisualReference};
use crate::Vec6;
use crate::error::{Error, Result};
use crate::marker::StereoObservation;
use crate::vcc::MarkerFeatures;

/// The controllers (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The kinematic VCC law, velocity output.
    Kinematic,
    /// The classical 16-feature stereo IBVS law, velocity output.
    Classical,
    /// The adaptive second-order sliding-mode controller, torque output.
    Smc,
    /// The sliding-mode controller with velocity output.
    SmcVelocity,
}

impl ControllerKind {
    /// Every kind, in the order of the module table.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Kinematic,
        ControllerKind::Classical,
        ControllerKind::Smc,
        ControllerKind::SmcVelocity,
    ];

    /// The name in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kinematic => "kinematic",
            Self::Classical => "classical",
            Self::Smc => "smc",
            Self::SmcVelocity => "smc-velocity",
        }
    }

    /// The kind of a [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The output of the kind.
    pub fn output(self) -> OutputMode {
        match self {
            Self::Smc => OutputMode::Torque,
            Self::Kinematic | Self::Classical | Self::SmcVelocity => OutputMode::Velocity,
        }
    }

    /// True for the kinds that use the VCC features (all but the classical law).
    pub fn uses_vcc(self) -> bool {
        self != Self::Classical
    }
}

/// The gains and limits that every kind takes from its configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerGains {
    /// `K_p`, 1/s per visual channel (kinematic, SMC) or per twist channel (classical).
    pub k_p: Vec6,
    /// Joint speed limits, rad/s.
    pub speed_limit: Vec6,
    /// Joint torque limits, N m (SMC).
    pub torque_limit: Vec6,
    /// `kappa` of the SMC (`None`: the base configuration's).
    pub kappa: Option<f64>,
    /// Parameter adaptation of the SMC on or off.
    pub adaptation: bool,
}

/// The inputs of one tick.
#[derive(Debug, Clone, Copy)]
pub struct ControlInputs<'a> {
    /// The held frame's VCC features (`None` if the frame is not usable by the VCC model; the
    /// VCC kinds then fail with [`Error::NonFinite`]).
    pub features: Option<&'a MarkerFeatures>,
    /// The held frame's corner pixels (distorted, as measured).
    pub observation: &'a StereoObservation,
    /// Joint angles, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qdot: Vec6,
    /// The visual reference (VCC kinds; `None` if the goal is not valid for the VCC model, which
    /// only the classical law accepts).
    pub reference: Option<&'a VisualReference>,
    /// Time, s.
    pub t: f64,
    /// The tick, s.
    pub dt: f64,
}

/// The conditioning the supervisor watches: `max(cond J_s's robot part, cond J_X)` for the VCC
/// kinds, `cond(Ad J)` for the classical law (its `cond(L_hat)` is in its diagnostics).
pub type Conditioning = f64;

/// One controller of any kind, as one fixed-size value (no heap).
#[derive(Debug, Clone)]
// vcc-core has no heap, so the large variant cannot be boxed; a controller is built once.
#[allow(clippy::large_enum_variant)]
pub enum Controller {
    /// [`ControllerKind::Kinematic`].
    Kinematic(KinematicLaw),
    /// [`ControllerKind::Classical`].
    Classical(ClassicalJointLaw),
    /// [`ControllerKind::Smc`] and [`ControllerKind::SmcVelocity`].
    Smc(SmcController),
}

impl Controller {
    /// Builds `kind` on `chain`. `smc_base` gives the SMC gains not in `gains` (for the UR5:
    /// [`tuned_smc`](crate::robot::ur5::tuned_smc)); `desired` is the desired corner view (the
    /// classical law's `s_d`).
    pub fn build(
        kind: ControllerKind,
        chain: VisualChain,
        smc_base: SmcConfig,
        gains: &ControllerGains,
        desired: &StereoObservation,
    ) -> Result<Self> {
        match kind {
            ControllerKind::Kinematic => Ok(Self::Kinematic(KinematicLaw::new(
                chain,
                gains.k_p,
                gains.speed_limit,
            )?)),
            ControllerKind::Classical => Ok(Self::Classical(ClassicalJointLaw::new(
                chain,
                gains.k_p,
                gains.speed_limit,
                desired,
            )?)),
            ControllerKind::Smc | ControllerKind::SmcVelocity => {
                let mut c = smc_base;
                c.k_p = gains.k_p;
                if let Some(k) = gains.kappa {
                    c.kappa = k;
                }
                c.adaptation = gains.adaptation;
                c.output = kind.output();
                c.torque_limit = gains.torque_limit;
                c.speed_limit = gains.speed_limit;
                let theta0 = chain.chain().theta_friction();
                Ok(Self::Smc(SmcController::new(chain, c, theta0)?))
            }
        }
    }

    /// The kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Kinematic(_) => ControllerKind::Kinematic,
            Self::Classical(_) => ControllerKind::Classical,
            Self::Smc(s) if s.config().output == OutputMode::Torque => ControllerKind::Smc,
            Self::Smc(_) => ControllerKind::SmcVelocity,
        }
    }

    /// The visual chain the controller uses.
    pub fn chain(&self) -> &VisualChain {
        match self {
            Self::Kinematic(k) => k.chain(),
            Self::Classical(c) => c.chain(),
            Self::Smc(s) => s.chain(),
        }
    }

    /// A new desired view (a new target): the classical law rebuilds its `s_d`; the VCC kinds
    /// take the reference with every step and ignore this.
    pub fn set_desired(&mut self, desired: &StereoObservation) -> Result<()> {
        match self {
            Self::Classical(c) => c.set_desired(desired),
            Self::Kinematic(_) | Self::Smc(_) => Ok(()),
        }
    }

    /// One tick: the command and the conditioning of the step.
    ///
    /// Instructions per step of the sliding-mode controller (torque output, regressor included;
    /// `smc_pixels` adds the feature extraction; `vcc bench count`):
    ///
    /// <!-- step-counts:begin -->
    /// | controller | instructions per step |
    /// |---|---|
    /// | `smc` | 27,348 |
    /// | `smc_pixels` | 27,728 |
    ///
    /// Measured by `bash scripts/step-counts.sh`: 2000 steps of the `vcc bench worst-case` inputs
    /// under callgrind, commit 1d4d940, rustc 1.95.0, valgrind-3.19.0.
    /// <!-- step-counts:end -->
    pub fn step(&mut self, inp: &ControlInputs<'_>) -> Result<(Command, Conditioning)> {
        match self {
            Self::Kinematic(k) => {
                let (f, r) = vcc_inputs(inp)?;
                let c = k.step(f, &inp.q, r)?;
                let d = k.diagnostics();
                Ok((c, d.cond_j.max(d.cond_jx)))
            }
            Self::Classical(c) => {
                let cmd = c.step(inp.observation, &inp.q)?;
                Ok((cmd, c.diagnostics().cond_j))
            }
            Self::Smc(s) => {
                let (f, r) = vcc_inputs(inp)?;
                let c = s.step(&SmcInputs {
                    features: f,
                    q: inp.q,
                    qdot: inp.qdot,
                    reference: r,
                    t: inp.t,
                    dt: inp.dt,
                })?;
                let d = s.diagnostics();
                Ok((c, d.cond_j.max(d.cond_jx)))
            }
        }
    }

    /// The conditioning of the current inputs without stepping (outside Servoing, so that the
    /// supervisor can tell when the view is good enough to start): see [`Conditioning`].
    pub fn conditioning(&self, inp: &ControlInputs<'_>) -> Result<Conditioning> {
        match self {
            Self::Classical(c) => c.conditioning(&inp.q),
            Self::Kinematic(_) | Self::Smc(_) => {
                let (f, r) = vcc_inputs(inp)?;
                let chain = self.chain();
                let m = chain.measure(f, r)?;
                let fac = chain.factor(&inp.q, &m.p_o)?;
                Ok(fac.cond_j().max(m.cond_jx))
            }
        }
    }

    /// Restarts the sliding-mode surface (on (re-)entering Servoing, or a new target), keeping
    /// the parameter estimate; the other kinds are memoryless.
    pub fn restart(&mut self, inp: &ControlInputs<'_>) -> Result<()> {
        match self {
            Self::Smc(s) => {
                let (f, r) = vcc_inputs(inp)?;
                s.reset_keep_estimate(&SmcInputs {
                    features: f,
                    q: inp.q,
                    qdot: inp.qdot,
                    reference: r,
                    t: inp.t,
                    dt: inp.dt,
                })
            }
            Self::Kinematic(_) | Self::Classical(_) => Ok(()),
        }
    }
}

/// The features and the reference a VCC kind needs ([`Error::InvalidParameter`] without them).
fn vcc_inputs<'a>(inp: &ControlInputs<'a>) -> Result<(&'a MarkerFeatures, &'a VisualReference)> {
    match (inp.features, inp.reference) {
        (Some(f), Some(r)) => Ok((f, r)),
        _ => Err(Error::InvalidParameter),
    }
}
