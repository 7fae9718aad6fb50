//! The sliding-mode step as it was before session 12 (the dense 6 x 72 regressor, three separate
//! forward kinematics, the vector temporaries of the adaptation law), kept as the reference the
//! lean [`SmcController::step`] is compared with (`tests` in the parent module).

use super::*;

impl SmcController {
    pub(super) fn surface_reference(&self, inp: &SmcInputs<'_>) -> Result<super::Surface> {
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
        let fac = self.chain.factor_with(&inp.q, &m.j_x)?;
        let dd_w = fac.apply(&inp.qdot) - inp.reference.dw;
        let s_s = dd_w + self.cfg.k_p.component_mul(&m.e);
        Ok(super::Surface {
            m,
            fac,
            dd_w,
            s_s,
            locals: self.chain.chain().locals(&inp.q),
        })
    }

    /// The step before session 12 (dense 6 x 72 regressor, separate forward kinematics), kept
    /// as the reference of the lean [`SmcController::step`]. Resets implicitly on the
    /// first call. On an error (a §2.4 check, the guard, a non-finite input) nothing of the state
    /// changes and the caller should apply [`SmcController::fallback`].
    pub(crate) fn step_reference(&mut self, inp: &SmcInputs<'_>) -> Result<Command> {
        let sf = self.surface_reference(inp)?;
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
            let jdot =
                self.chain
                    .jdot_factored(&sf.fac, &inp.q, &inp.qdot, &sf.m.p_o, &qdot_r_raw)?;
            qddot_r = sf.fac.solve(&(ddw_sr - jdot)) * scale;
            let y = self
                .chain
                .chain()
                .regressor_friction(&inp.q, &inp.qdot, &qdot_r, &qddot_r)?;
            if cfg.adaptation {
                let g = y.tr_mul(&s_q);
                let leak = (theta - self.theta0) * cfg.leakage;
                theta -= (cfg.gamma.component_mul(&g) + leak) * inp.dt;
                if cfg.project {
                    project_signs(&mut theta);
                }
            }
            tau_raw =
                -cfg.k_d.component_mul(&s_q) + y * theta + cfg.armature.component_mul(&qddot_r);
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
        finite(&theta)?;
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
}
