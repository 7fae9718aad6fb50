//! The adaptive second-order sliding-mode controller of docs/method.md §7 (paper eqs 17-20), with
//! torque output (eq 17) or joint-velocity output (`qdot_r`, for velocity-controlled arms).
//!
//! **Per tick** (period `dt`, time `t`; docs/method.md §7 steps 1-7):
//! 1. `e = [X_s(o) - X_sd(o); e_w]` ([`VisualChain::measure`]).
//! 2. `dW_s = J_s qdot`, `DdW_s = dW_s - dW_sd`.
//! 3. `S_s = DdW_s + K_p e`, `S_sd = S_s(t0) exp(-kappa (t - t0))`, `S_sdelta = S_s - S_sd`.
//! 4. `sigma1 += dt S_sdelta`, `sigma2 += dt sgn_eps(S_sdelta)` (semi-implicit: updated before
//!    use), `sgn_eps(x) = tanh(x/eps)` (eps = `eps_lin` px/s or `eps_ang` rad/s) or the sign.
//! 5. `dW_sr = dW_sd - K_p e + S_sd - K_1 sigma1 - K_2 sigma2`, `qdot_r = J_s^-1 dW_sr`;
//!    `ddW_sr = ddW_sd - K_p DdW_s - kappa S_sd - K_1 S_sdelta - K_2 sgn_eps(S_sdelta)`,
//!    `qddot_r = J_s^-1 (ddW_sr - Jdot_s qdot_r)`.
//! 6. `S_q = qdot - qdot_r` (`= J_s^-1 (S_sdelta + K_1 sigma1 + K_2 sigma2)`).
//! 7. Torque mode: `Theta_hat -= dt (Gamma Y_r^T S_q + sigma (Theta_hat - Theta_hat(0)))` (if
//!    adaptation is on; `sigma` = [`SmcConfig::leakage`]), projected onto the sign constraints
//!    ([`project_signs`], if [`SmcConfig::project`]), then
//!    `tau = -K_d S_q + Y_r(q, qdot, qdot_r, qddot_r) Theta_hat + I_a qddot_r`, clamped to the
//!    torque limits (flagged). Velocity mode: `qdot_cmd = qdot_r`.
//!
//! **Speed limit.** If some `|qdot_r,i|` exceeds its limit, `qdot_r` and `qddot_r` are scaled by
//! the same factor so that all are within the limits (docs/method.md §7 "velocity output"; flagged in
//! [`Command::speed_scale`]). In velocity mode that is the output; in torque mode it bounds the
//! reference the joints are servoed to.
//!
//! **Choices beyond docs/method.md.** `Gamma` is diagonal (`gamma_i`, `Theta` of 72 = rigid body +
//! friction, docs/method.md §7 order); `I_a` is a *known* diagonal armature (reflected rotor
//! inertia, kg m^2), added to `M` in the plant and as the feed-forward `I_a qddot_r` here, not
//! adapted (default 0, i.e. docs/method.md's model). Nothing of the state changes on an error; the
//! caller applies [`SmcController::fallback`].

use super::visual_chain::{JsFactor, VisualChain, VisualMeasurement, VisualReference};
use crate::error::{Error, Result, finite};
use crate::robot::{JOINTS, N_RIGID, ThetaFriction};
use crate::vcc::MarkerFeatures;
use crate::{Mat3, Vec3, Vec6};

#[cfg(test)]
mod reference;
#[cfg(test)]
mod tests;

/// How `sgn_eps` is evaluated (docs/method.md §7 step 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SignMode {
    /// `tanh(x/eps)` (default; "chattering-free" only for `qdot_r`, docs/method.md §7).
    #[default]
    Tanh,
    /// The exact sign (0 at 0).
    Exact,
}

/// What the controller outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputMode {
    /// Joint torques (eq 17).
    #[default]
    Torque,
    /// Joint velocities `qdot_cmd = qdot_r` for a velocity-controlled arm.
    Velocity,
}

/// Gains, limits and options of the controller (docs/method.md §7). All vectors are per visual
/// channel `(u_l, v_l, u_rv, w_x, w_y, w_z)` or per joint as stated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcConfig {
    /// `K_p` (diagonal, 1/s), per visual channel.
    pub k_p: Vec6,
    /// `K_1` (diagonal, 1/s), per visual channel.
    pub k_1: Vec6,
    /// `K_2` (diagonal; px/s^2 for the linear, rad/s^2 for the angular channels).
    pub k_2: Vec6,
    /// `kappa` (1/s): decay of `S_sd`.
    pub kappa: f64,
    /// `K_d` (diagonal, N m s/rad), per joint.
    pub k_d: Vec6,
    /// The diagonal of `Gamma` (SPD), per parameter (docs/method.md §7 order, 72 with friction).
    pub gamma: ThetaFriction,
    /// `eps` of `sgn_eps` on the linear channels, px/s (default 1).
    pub eps_lin: f64,
    /// `eps` of `sgn_eps` on the angular channels, rad/s (default 0.01).
    pub eps_ang: f64,
    /// `tanh` or the exact sign.
    pub sign: SignMode,
    /// Torque or velocity output.
    pub output: OutputMode,
    /// Torque limits, N m, per joint.
    pub torque_limit: Vec6,
    /// Speed limits, rad/s, per joint.
    pub speed_limit: Vec6,
    /// Whether `Theta_hat` is adapted (torque mode only).
    pub adaptation: bool,
    /// Leakage (sigma-modification) rate `sigma`, 1/s, >= 0: the update is
    /// `Theta_hat -= dt (Gamma Y_r^T S_q + sigma (Theta_hat - Theta_hat(0)))` (docs/method.md §7.1).
    /// It keeps the estimate bounded without persistent excitation, `|Theta_hat,i - Theta_0,i| <=
    /// sup |(Gamma Y_r^T S_q)_i| / sigma`, at the price of a bias towards `Theta_hat(0)`. 0 = the
    /// plain gradient law.
    pub leakage: f64,
    /// Project `Theta_hat` after each update onto the sign constraints every physical body and
    /// friction model meets: link masses, the diagonal inertias `Ixx, Iyy, Izz` about the joint
    /// frame origin and the friction coefficients `Fv, Fc` clamped to >= 0 (docs/method.md §7.1).
    /// Off by default and in the tuned UR5 gains.
    pub project: bool,
    /// Known diagonal armature (reflected rotor inertia), kg m^2, per joint (default 0).
    pub armature: Vec6,
}

/// Offsets, within each link's 10 parameters `[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`,
/// of those that must be >= 0 (the mass and the diagonal inertias about the joint frame origin).
const NONNEG_PER_LINK: [usize; 4] = [0, 4, 6, 9];

/// Clamps to >= 0 the parameters that are non-negative for every physical body (link masses, the
/// diagonal inertias about the {i} origin) and friction model (`Fv`, `Fc`): the projection of
/// `Theta_hat` onto that box in the metric of the diagonal `Gamma^-1`, which keeps the gradient
/// law's Lyapunov decrease (docs/method.md §7.1).
pub fn project_signs(theta: &mut ThetaFriction) {
    for link in 0..crate::robot::JOINTS {
        for off in NONNEG_PER_LINK {
            if let Some(x) = theta.get_mut(link * crate::robot::inertia::PARAMS_PER_LINK + off)
                && *x < 0.0
            {
                *x = 0.0;
            }
        }
    }
    for x in theta.iter_mut().skip(N_RIGID) {
        if *x < 0.0 {
            *x = 0.0;
        }
    }
}

/// Default `gamma` of `Gamma = gamma diag(Theta_nom^2 + 1e-6)` (docs/method.md §7 starting gains).
pub const DEFAULT_GAMMA: f64 = 1e-2;

impl SmcConfig {
    /// docs/method.md §7's starting gains for the UR5 at 1 kHz: `K_p = 4`, `kappa = 20`, `K_1 = 10`,
    /// `K_2 = (5, 5, 5, 0.02, 0.02, 0.02)`, `K_d = diag(40, 40, 20, 5, 5, 5)`,
    /// `Gamma = 1e-2 diag(Theta_nom^2 + 1e-6)`, `eps = 1 px/s / 0.01 rad/s`, tanh, torque output,
    /// the chain's limits, adaptation on, no armature.
    pub fn starting(theta_nom: &ThetaFriction, limits: &crate::robot::JointLimits) -> Self {
        Self {
            k_p: Vec6::repeat(4.0),
            k_1: Vec6::repeat(10.0),
            k_2: Vec6::new(5.0, 5.0, 5.0, 0.02, 0.02, 0.02),
            kappa: 20.0,
            k_d: Vec6::new(40.0, 40.0, 20.0, 5.0, 5.0, 5.0),
            gamma: gamma_diag(DEFAULT_GAMMA, theta_nom, 1e-6, 1e-6),
            eps_lin: 1.0,
            eps_ang: 0.01,
            sign: SignMode::Tanh,
            output: OutputMode::Torque,
            torque_limit: limits.torque,
            speed_limit: limits.speed,
            adaptation: true,
            leakage: 0.0,
            project: false,
            armature: Vec6::zeros(),
        }
    }

    fn validate(&self) -> Result<()> {
        for v in [
            &self.k_p,
            &self.k_1,
            &self.k_2,
            &self.k_d,
            &self.torque_limit,
            &self.speed_limit,
            &self.armature,
        ] {
            finite(v)?;
        }
        finite(&self.gamma)?;
        let s = [self.kappa, self.eps_lin, self.eps_ang, self.leakage];
        if !s.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite);
        }
        let pos = |v: &Vec6| v.iter().all(|x| *x > 0.0);
        let nonneg = |v: &Vec6| v.iter().all(|x| *x >= 0.0);
        if !(pos(&self.k_p)
            && nonneg(&self.k_1)
            && nonneg(&self.k_2)
            && pos(&self.k_d)
            && pos(&self.torque_limit)
            && pos(&self.speed_limit)
            && nonneg(&self.armature)
            && self.gamma.iter().all(|x| *x >= 0.0)
            && self.kappa > 0.0
            && self.eps_lin > 0.0
            && self.eps_ang > 0.0
            && self.leakage >= 0.0)
        {
            return Err(Error::InvalidParameter);
        }
        Ok(())
    }
}

/// `Gamma = gamma diag(Theta_nom^2 + floor)`, with `floor = rigid_floor` on the 60 rigid-body
/// parameters (docs/method.md §7: 1e-6) and `friction_floor` on the 12 friction parameters (whose
/// nominal value is usually 0, so that docs/method.md's floor would freeze them; their scale is
/// about 1 N m or N m s/rad).
pub fn gamma_diag(
    gamma: f64,
    theta_nom: &ThetaFriction,
    rigid_floor: f64,
    friction_floor: f64,
) -> ThetaFriction {
    let mut g = ThetaFriction::zeros();
    for (k, (gi, t)) in g.iter_mut().zip(theta_nom.iter()).enumerate() {
        let floor = if k < N_RIGID {
            rigid_floor
        } else {
            friction_floor
        };
        *gi = gamma * (t * t + floor);
    }
    g
}

/// The inputs of one control tick.
#[derive(Debug, Clone, Copy)]
pub struct SmcInputs<'a> {
    /// The current (latest available) marker features, px.
    pub features: &'a MarkerFeatures,
    /// Joint angles, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qdot: Vec6,
    /// The desired visual trajectory at `t`.
    pub reference: &'a VisualReference,
    /// Time, s.
    pub t: f64,
    /// Control period, s (`> 0`).
    pub dt: f64,
}

/// The command of one tick. Always finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Which output applies.
    pub output: OutputMode,
    /// Joint torques, N m (torque mode; zero in velocity mode), after the clamp.
    pub tau: Vec6,
    /// Joint velocities, rad/s: the command in velocity mode; `qdot_r` in torque mode.
    pub qdot: Vec6,
    /// True if some torque was clamped to its limit.
    pub torque_saturated: bool,
    /// The uniform factor (`<= 1`) applied to `qdot_r` to respect the speed limits.
    pub speed_scale: f64,
}

/// The controller's integral states (docs/method.md §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcState {
    /// `sigma1 = int S_sdelta dt` (px, rad).
    pub sigma1: Vec6,
    /// `sigma2 = int sgn_eps(S_sdelta) dt` (s).
    pub sigma2: Vec6,
    /// `S_s(t0)` (px/s, rad/s).
    pub s_s0: Vec6,
    /// `t0`, s.
    pub t0: f64,
    /// False until the first [`SmcController::reset`] (the first step resets implicitly).
    pub started: bool,
}

impl SmcState {
    const ZERO: SmcState = SmcState {
        sigma1: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        sigma2: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        s_s0: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        t0: 0.0,
        started: false,
    };
}

/// What the last successful step computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcDiagnostics {
    /// The visual error `e`.
    pub e: Vec6,
    /// `X_s(o)`, px.
    pub xs: Vec3,
    /// `S_s`.
    pub s_s: Vec6,
    /// `S_sd`.
    pub s_sd: Vec6,
    /// `S_sdelta`.
    pub s_delta: Vec6,
    /// `S_q`, rad/s.
    pub s_q: Vec6,
    /// `qdot_r`, rad/s (after the speed scaling).
    pub qdot_r: Vec6,
    /// `qddot_r`, rad/s^2 (zero in velocity mode, where it is not needed).
    pub qddot_r: Vec6,
    /// The torque before the clamp, N m (zero in velocity mode).
    pub tau_unclamped: Vec6,
    /// `cond(J(q))`.
    pub cond_j: f64,
    /// `cond(J_X(p_o))`.
    pub cond_jx: f64,
    /// True if damped least squares was used (inside the guard's band).
    pub damped: bool,
}

impl SmcDiagnostics {
    const ZERO: SmcDiagnostics = SmcDiagnostics {
        e: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        xs: Vec3::new(0.0, 0.0, 0.0),
        s_s: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        s_sd: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        s_delta: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        s_q: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        qdot_r: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        qddot_r: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        tau_unclamped: Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        cond_j: 0.0,
        cond_jx: 0.0,
        damped: false,
    };
}

/// The adaptive second-order sliding-mode controller (docs/method.md §7; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcController {
    chain: VisualChain,
    cfg: SmcConfig,
    theta0: ThetaFriction,
    theta_hat: ThetaFriction,
    state: SmcState,
    diag: SmcDiagnostics,
    /// The last measurement and the features and reference it was made from (they change with
    /// a camera frame or a target, 30 Hz; the controller runs at 1 kHz): reused while they are
    /// the same bit for bit, so the result is the same as measuring again. Kept only after a
    /// successful step or reset (on an error nothing changes).
    memo: Option<(MarkerFeatures, VisualReference, VisualMeasurement)>,
}

/// `S_s` and what it is made of, for one set of inputs.
struct Surface {
    m: VisualMeasurement,
    fac: JsFactor,
    dd_w: Vec6,
    s_s: Vec6,
    /// The local transforms of `q` ([`crate::robot::Chain::locals`]), shared by `J(q)` and the
    /// regressor.
    locals: [(Mat3, Vec3); JOINTS],
}

/// The uniform factor that brings every `|x_i|` within `lim_i`.
pub(crate) fn speed_scale(x: &Vec6, lim: &Vec6) -> f64 {
    let mut s: f64 = 1.0;
    for (v, l) in x.iter().zip(lim.iter()) {
        let a = v.abs();
        if a > *l {
            s = s.min(l / a);
        }
    }
    s
}

impl SmcController {
    /// A controller for the visual chain (whose robot model supplies the regressor), the
    /// configuration and the initial estimate `Theta_hat(0) = theta0` (72 parameters, docs/method.md
    /// §7 order). [`Error::InvalidParameter`] / [`Error::NonFinite`] for bad gains or limits.
    pub fn new(chain: VisualChain, cfg: SmcConfig, theta0: ThetaFriction) -> Result<Self> {
        cfg.validate()?;
        finite(&theta0)?;
        Ok(Self {
            chain,
            cfg,
            theta0,
            theta_hat: theta0,
            state: SmcState::ZERO,
            diag: SmcDiagnostics::ZERO,
            memo: None,
        })
    }

    /// The visual chain.
    pub fn chain(&self) -> &VisualChain {
        &self.chain
    }

    /// The configuration.
    pub fn config(&self) -> &SmcConfig {
        &self.cfg
    }

    /// Replaces the configuration (gains, modes), keeping the states.
    pub fn set_config(&mut self, cfg: SmcConfig) -> Result<()> {
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
    }

    /// The parameter estimate `Theta_hat`.
    pub fn theta_hat(&self) -> &ThetaFriction {
        &self.theta_hat
    }

    /// `Theta_hat(0)`.
    pub fn theta0(&self) -> &ThetaFriction {
        &self.theta0
    }

    /// The integral states.
    pub fn state(&self) -> &SmcState {
        &self.state
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &SmcDiagnostics {
        &self.diag
    }

    fn sgn(&self, x: &Vec6) -> Vec6 {
        let mut out = Vec6::zeros();
        for (k, (o, v)) in out.iter_mut().zip(x.iter()).enumerate() {
            let eps = if k < 3 {
                self.cfg.eps_lin
            } else {
                self.cfg.eps_ang
            };
            *o = match self.cfg.sign {
                SignMode::Tanh => libm::tanh(v / eps),
                SignMode::Exact => {
                    if *v > 0.0 {
                        1.0
                    } else if *v < 0.0 {
                        -1.0
                    } else {
                        0.0
                    }
                }
            };
        }
        out
    }

    #[inline(always)]
    fn surface(&self, inp: &SmcInputs<'_>) -> Result<Surface> {
        finite(&inp.q)?;
        finite(&inp.qdot)?;
        finite(&inp.reference.dw)?;
        finite(&inp.reference.ddw)?;
        if !(inp.t.is_finite() && inp.dt.is_finite()) {
            return Err(Error::NonFinite);
        }
        if !(inp.dt > 0.0) {
            return Err(Error::InvalidParameter);
        }
        let m = match &self.memo {
            Some((f, r, m)) if f == inp.features && r == inp.reference => *m,
            _ => self.chain.measure(inp.features, inp.reference)?,
        };
        // one forward kinematics of q for J(q) (the factor) and the regressor
        let robot = self.chain.chain();
        let locals = robot.locals(&inp.q);
        let frames = robot.link_frames_from_locals(&locals);
        let fac = self.chain.factor_with_frames(&frames, &m.j_x)?;
        let dd_w = fac.apply(&inp.qdot) - inp.reference.dw;
        let s_s = dd_w + self.cfg.k_p.component_mul(&m.e);
        Ok(Surface {
            m,
            fac,
            dd_w,
            s_s,
            locals,
        })
    }

    /// Restarts the controller at `t0 = inputs.t`: `sigma1 = sigma2 = 0`, `S_s(t0)` from the
    /// inputs, and `Theta_hat = Theta_hat(0)`. Nothing changes on an error.
    pub fn reset(&mut self, inputs: &SmcInputs<'_>) -> Result<()> {
        self.reset_keep_estimate(inputs)?;
        self.theta_hat = self.theta0;
        Ok(())
    }

    /// [`SmcController::reset`] without resetting `Theta_hat` (for example a new target).
    pub fn reset_keep_estimate(&mut self, inputs: &SmcInputs<'_>) -> Result<()> {
        let s = self.surface(inputs)?;
        finite(&s.s_s)?;
        self.state = SmcState {
            sigma1: Vec6::zeros(),
            sigma2: Vec6::zeros(),
            s_s0: s.s_s,
            t0: inputs.t,
            started: true,
        };
        self.memo = Some((*inputs.features, *inputs.reference, s.m));
        Ok(())
    }

    /// One control tick (docs/method.md §7 steps 1-7; see the module docs). Resets implicitly on the
    /// first call. On an error (a §2.4 check, the guard, a non-finite input) nothing of the state
    /// changes and the caller should apply [`SmcController::fallback`].
    pub fn step(&mut self, inp: &SmcInputs<'_>) -> Result<Command> {
        let sf = self.surface(inp)?;
        let mut state = self.state;
        if !state.started {
            state = SmcState {
                sigma1: Vec6::zeros(),
                sigma2: Vec6::zeros(),
                s_s0: sf.s_s,
                t0: inp.t,
                started: true,
            };
        }
        let cfg = &self.cfg;
        let r = inp.reference;
        let el = (inp.t - state.t0).max(0.0);
        let s_sd = state.s_s0 * libm::exp(-cfg.kappa * el);
        let s_delta = sf.s_s - s_sd;
        let sg = self.sgn(&s_delta);
        state.sigma1 += s_delta * inp.dt;
        state.sigma2 += sg * inp.dt;
        let dw_sr = r.dw - cfg.k_p.component_mul(&sf.m.e) + s_sd
            - cfg.k_1.component_mul(&state.sigma1)
            - cfg.k_2.component_mul(&state.sigma2);
        let qdot_r_raw = sf.fac.solve(&dw_sr);
        let scale = speed_scale(&qdot_r_raw, &cfg.speed_limit);
        let qdot_r = qdot_r_raw * scale;
        let mut qddot_r = Vec6::zeros();
        let mut tau_raw = Vec6::zeros();
        let mut tau = Vec6::zeros();
        let mut saturated = false;
        let mut theta = self.theta_hat;
        let s_q = inp.qdot - qdot_r;
        if cfg.output == OutputMode::Torque {
            let ddw_sr = r.ddw
                - cfg.k_p.component_mul(&sf.dd_w)
                - s_sd * cfg.kappa
                - cfg.k_1.component_mul(&s_delta)
                - cfg.k_2.component_mul(&sg);
            // d/dt (scale qdot_r_raw) with the scale held: scale J_s^-1 (ddW_sr - Jdot_s qdot_r_raw)
            let jdot = self.chain.jdot_factored_lean(
                &sf.fac,
                &inp.q,
                &inp.qdot,
                &sf.m.p_o,
                &qdot_r_raw,
            )?;
            qddot_r = sf.fac.solve(&(ddw_sr - jdot)) * scale;
            finite(&qdot_r)?;
            finite(&qddot_r)?;
            // the regressor's two products without forming it, on the locals of q computed once
            let y = self
                .chain
                .chain()
                .regressor_terms(&sf.locals, &inp.qdot, &qdot_r, &qddot_r);
            if cfg.adaptation {
                let g = y.tr_mul(&s_q);
                // theta -= (Gamma g + sigma (theta - theta0)) dt, element by element
                // (slice iterators: nalgebra's own element iterators are several times slower)
                for (((t, t0), gk), gam) in theta
                    .as_mut_slice()
                    .iter_mut()
                    .zip(self.theta0.as_slice())
                    .zip(g.as_slice())
                    .zip(cfg.gamma.as_slice())
                {
                    *t -= (gam * gk + (*t - t0) * cfg.leakage) * inp.dt;
                }
                if cfg.project {
                    project_signs(&mut theta);
                }
            }
            tau_raw =
                -cfg.k_d.component_mul(&s_q) + y.mul(&theta) + cfg.armature.component_mul(&qddot_r);
            for ((t, raw), lim) in tau
                .iter_mut()
                .zip(tau_raw.iter())
                .zip(cfg.torque_limit.iter())
            {
                if raw.abs() > *lim {
                    saturated = true;
                }
                *t = raw.clamp(-lim, *lim);
            }
        }
        finite(&qdot_r)?;
        finite(&qddot_r)?;
        finite(&tau)?;
        // (a slice: nalgebra's element iterator over the 72 parameters is slower)
        if !theta.as_slice().iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite);
        }
        finite(&state.sigma1)?;
        finite(&state.sigma2)?;
        // commit
        self.state = state;
        self.theta_hat = theta;
        self.memo = Some((*inp.features, *inp.reference, sf.m));
        self.diag = SmcDiagnostics {
            e: sf.m.e,
            xs: sf.m.xs,
            s_s: sf.s_s,
            s_sd,
            s_delta,
            s_q,
            qdot_r,
            qddot_r,
            tau_unclamped: tau_raw,
            cond_j: sf.fac.cond_j(),
            cond_jx: sf.m.cond_jx,
            damped: sf.fac.damped(),
        };
        Ok(Command {
            output: cfg.output,
            tau,
            qdot: qdot_r,
            torque_saturated: saturated,
            speed_scale: scale,
        })
    }

    /// The safe command when [`SmcController::step`] fails: in torque mode, hold the arm with the
    /// estimated gravity and damping, `tau = g_hat(q) - K_d qdot` (clamped; zero if even that
    /// cannot be evaluated); in velocity mode, zero velocity.
    pub fn fallback(&self, q: &Vec6, qdot: &Vec6) -> Command {
        let mut cmd = Command {
            output: self.cfg.output,
            tau: Vec6::zeros(),
            qdot: Vec6::zeros(),
            torque_saturated: false,
            speed_scale: 1.0,
        };
        if self.cfg.output == OutputMode::Torque {
            let z = Vec6::zeros();
            let rigid = self.theta_hat.fixed_rows::<N_RIGID>(0).into_owned();
            if let (Ok(y), true) = (
                self.chain.chain().regressor(q, &z, &z, &z),
                qdot.iter().all(|v| v.is_finite()),
            ) {
                let raw = y * rigid - self.cfg.k_d.component_mul(qdot);
                for ((t, r), lim) in cmd
                    .tau
                    .iter_mut()
                    .zip(raw.iter())
                    .zip(self.cfg.torque_limit.iter())
                {
                    if r.abs() > *lim {
                        cmd.torque_saturated = true;
                    }
                    *t = if r.is_finite() {
                        r.clamp(-lim, *lim)
                    } else {
                        0.0
                    };
                }
            }
        }
        cmd
    }
}
