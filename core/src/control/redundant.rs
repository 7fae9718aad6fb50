//! The kinematic visual law for a **redundant** arm (`N > 6` joints, e.g. the 7-joint Franka
//! Panda) with the 6-D visual task (docs/method.md §7 "Redundant arms").
//!
//! **Task.** As [`KinematicLaw`](super::KinematicLaw): the visual error `e` (px, rad) of the
//! marker and the desired visual velocity `w_s = dW_sd - K_p e`. Since `J_s = J_img Ad J(q)` with
//! `J_img Ad` a 6 x 6 invertible map, `J_s qdot = w_s` is the flange task `J(q) qdot = u` with
//! `u = Ad^-1 J_img^-1 w_s` (the flange twist `[v_f; w_f]` in the base frame b, m/s and rad/s),
//! and its minimum-norm solution and null space are those of `J` (6 x N).
//!
//! **Law (minimum norm plus joint centring).**
//! `qdot = J^+ u + (I - J^+ J) z`, `J^+ = J^T (J J^T + lambda^2 I)^-1`,
//! `z_i = k_c D_i (q_mid,i - q_i)`, `D_i = (Delta_min / Delta_i)^2`,
//! with `q_mid` the middle and `Delta_i = q_max,i - q_min,i` the range of joint i,
//! `Delta_min` the smallest range (so `D_i <= 1` and `k_c` is in 1/s); `z` is `-k_c` times the
//! gradient of Liegeois' joint-range criterion `sum_i D_i (q_i - q_mid,i)^2 / 2`. A joint
//! without finite limits gets `z_i = 0`. `lambda^2 = 0` unless `cond(J)` is inside the guard's
//! damped band ([`Guard`](super::Guard)); above `max_cond` the step is refused with [`Error::RobotSingular`].
//!
//! **Joint limits (saturation in the null space).** Each tick the position and speed limits are
//! turned into velocity bounds `lo_i <= qdot_i <= hi_i`:
//! `hi_i = clamp(k_lim (q_max,i - m_i - q_i), -v_i, v_i)`,
//! `lo_i = clamp(k_lim (q_min,i + m_i - q_i), -v_i, v_i)` (`m_i` a margin, `v_i` the speed
//! limit): with `k_lim dt <= 1` a joint can approach `q_max - m` only exponentially and never
//! cross it under Euler integration. The command then follows the SNS algorithm of Flacco, De
//! Luca and Khatib (ICRA 2012, "Motion control of redundant robots under joint constraints:
//! saturation in the null space"): while some bound is violated, the joint that hits its bound
//! first as the task is scaled up is **saturated** (held at that bound, its Jacobian column
//! removed) and the rest re-solved, so that the task is still met exactly by the other joints
//! (`N - 6` joints can be saturated this way); when that is no longer possible the task is
//! **scaled** by the largest `s in [0, 1]` that fits the bounds with the best saturation set
//! (the direction of `u` is kept, only its size shrinks). If even `s = 0` does not fit, the
//! centring term is dropped and the search repeated; a final per-joint clamp to `[lo, hi]`
//! (then the task is no longer exact, reported by [`RedundantDiagnostics::clamped`]) makes the
//! bounds hold in every case.
//!
//! Fixed-size, no heap, no panics; every output is finite or an error is returned.

use super::visual_chain::{ChainOptions, MarkerMount, VisualMeasurement, VisualReference};
use crate::error::{Error, Result, finite};
use crate::linalg::{Lu, cond6};
use crate::pose::Pose;
use crate::robot::{Chain, Jacobian, JointMat, JointVec};
use crate::vcc::{MarkerFeatures, VccModel};
use crate::{Mat3, Mat6, Vec3, Vec6};
use nalgebra::Cholesky;

/// Gains and limits of the [`RedundantLaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantConfig<const N: usize> {
    /// Visual gain `K_p` per channel, 1/s (`> 0`).
    pub k_p: Vec6,
    /// Joint-centring gain `k_c`, 1/s (`>= 0`; 0 = minimum norm only).
    pub k_c: f64,
    /// Position-limit gain `k_lim`, 1/s (`> 0`; keep `k_lim dt <= 1`).
    pub k_lim: f64,
    /// Margin `m_i` inside each position limit, rad or m (`>= 0`, less than half the range).
    pub margin: JointVec<N>,
    /// Speed limits `v_i`, rad/s or m/s (`> 0`; default the chain's).
    pub speed_limit: JointVec<N>,
}

impl<const N: usize> RedundantConfig<N> {
    /// Defaults for `chain`: `K_p = 1`, `k_c = 1`, `k_lim = 10`, margins 0.05 rad, the chain's
    /// speed limits.
    pub fn for_chain(chain: &Chain<N>) -> Self {
        Self {
            k_p: Vec6::repeat(1.0),
            k_c: 1.0,
            k_lim: 10.0,
            margin: JointVec::<N>::repeat(0.05),
            speed_limit: chain.limits().speed,
        }
    }
}

/// What the last successful [`RedundantLaw::step`] computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantDiagnostics<const N: usize> {
    /// The visual error `e` (px, rad).
    pub e: Vec6,
    /// `X_s(o)`, px.
    pub xs: Vec3,
    /// `cond(J(q))` of the 6 x N flange Jacobian.
    pub cond_j: f64,
    /// True if damped least squares was used.
    pub damped: bool,
    /// The task scale `s` (1 = the task met in full).
    pub task_scale: f64,
    /// Joints held at a velocity bound (SNS).
    pub saturated: [bool; N],
    /// True if the centring term had to be dropped to fit the bounds.
    pub centring_dropped: bool,
    /// True if the final clamp changed the command (the task is then not exact).
    pub clamped: bool,
}

impl<const N: usize> Default for RedundantDiagnostics<N> {
    fn default() -> Self {
        Self {
            e: Vec6::zeros(),
            xs: Vec3::zeros(),
            cond_j: 0.0,
            damped: false,
            task_scale: 1.0,
            saturated: [false; N],
            centring_dropped: false,
            clamped: false,
        }
    }
}

/// `J^+ = J^T (J J^T + lambda^2 I)^-1` of a 6 x N Jacobian (N x 6). [`Error::NotPositiveDefinite`]
/// if `J J^T + lambda^2 I` is not numerically positive definite (J rank-deficient, no damping).
pub fn pseudo_inverse<const N: usize>(j: &Jacobian<N>, lambda_sq: f64) -> Result<Jacobian6T<N>> {
    let jjt: Mat6 = j * j.transpose() + Mat6::identity() * lambda_sq;
    let chol = Cholesky::new(jjt).ok_or(Error::NotPositiveDefinite)?;
    let dmax = jjt.diagonal().max();
    let lmin = chol.l_dirty().diagonal().min();
    if !(lmin * lmin >= 1e-13 * dmax) {
        return Err(Error::NotPositiveDefinite);
    }
    let p = j.transpose() * chol.inverse();
    finite(&p)?;
    Ok(p)
}

/// An N x 6 matrix (a right pseudo-inverse of a 6 x N Jacobian).
pub type Jacobian6T<const N: usize> = nalgebra::SMatrix<f64, N, 6>;

/// The null-space projector `I - J^+ J` (N x N) for a pseudo-inverse `p` of `j`.
pub fn null_projector<const N: usize>(j: &Jacobian<N>, p: &Jacobian6T<N>) -> JointMat<N> {
    JointMat::<N>::identity() - p * j
}

/// `cond(J) = sqrt(cond(J J^T))` (2-norm) of a 6 x N Jacobian.
pub fn cond_6xn<const N: usize>(j: &Jacobian<N>) -> Result<f64> {
    let jjt: Mat6 = j * j.transpose();
    Ok(libm::sqrt(cond6(&jjt)?))
}

/// The joint-centring velocity `z_i = k_c D_i (q_mid,i - q_i)` (see the module docs), rad/s.
pub fn centring_velocity<const N: usize>(
    chain: &Chain<N>,
    q: &JointVec<N>,
    k_c: f64,
) -> JointVec<N> {
    let lim = chain.position_limits();
    let ranges = lim.max - lim.min;
    let dmin = ranges
        .iter()
        .copied()
        .filter(|r| r.is_finite())
        .fold(f64::INFINITY, f64::min);
    let mut z = JointVec::<N>::zeros();
    for ((((zi, lo), hi), r), qi) in z
        .iter_mut()
        .zip(lim.min.iter())
        .zip(lim.max.iter())
        .zip(ranges.iter())
        .zip(q.iter())
    {
        if r.is_finite() && dmin.is_finite() {
            let d = (dmin / r) * (dmin / r);
            *zi = k_c * d * (0.5 * (lo + hi) - qi);
        }
    }
    z
}

/// The velocity bounds `(lo, hi)` of the module docs for the joint state `q`.
pub fn velocity_bounds<const N: usize>(
    chain: &Chain<N>,
    q: &JointVec<N>,
    cfg: &RedundantConfig<N>,
) -> (JointVec<N>, JointVec<N>) {
    let lim = chain.position_limits();
    let mut lo = JointVec::<N>::zeros();
    let mut hi = JointVec::<N>::zeros();
    for ((((((l, h), v), qmin), qmax), m), qi) in lo
        .iter_mut()
        .zip(hi.iter_mut())
        .zip(cfg.speed_limit.iter())
        .zip(lim.min.iter())
        .zip(lim.max.iter())
        .zip(cfg.margin.iter())
        .zip(q.iter())
    {
        // infinite limits give +-inf here, clamped to the speed limit
        *h = (cfg.k_lim * (qmax - m - qi)).clamp(-v, *v);
        *l = (cfg.k_lim * (qmin + m - qi)).clamp(-v, *v);
    }
    (lo, hi)
}

/// The result of [`sns_velocity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnsResult<const N: usize> {
    /// The joint velocity, inside `[lo, hi]`.
    pub qdot: JointVec<N>,
    /// The task scale `s`.
    pub task_scale: f64,
    /// Saturated joints.
    pub saturated: [bool; N],
    /// The centring term was dropped.
    pub centring_dropped: bool,
    /// The final clamp changed the command.
    pub clamped: bool,
}

/// One SNS solve for the free-joint mask `w`, saturated values `qn` and null-space velocity
/// `z`: `qdot(s) = s a + b` (see the module docs).
fn sns_parts<const N: usize>(
    j: &Jacobian<N>,
    u: &Vec6,
    z: &JointVec<N>,
    w: &[bool; N],
    qn: &JointVec<N>,
    lambda_sq: f64,
) -> Result<(JointVec<N>, JointVec<N>)> {
    let mut jw = *j;
    let mut zw = *z;
    for ((mut col, free), zk) in jw.column_iter_mut().zip(w.iter()).zip(zw.iter_mut()) {
        if !free {
            col.fill(0.0);
            *zk = 0.0;
        }
    }
    let p = pseudo_inverse(&jw, lambda_sq)?;
    let a = p * u;
    let b = qn - p * (j * qn) + null_projector(&jw, &p) * zw;
    Ok((a, b))
}

/// The largest `s in [0, 1]` with `lo <= s a + b <= hi` (`None` if none), and the free joint
/// that bounds it (the first to hit its bound as `s` grows).
fn max_scale<const N: usize>(
    a: &JointVec<N>,
    b: &JointVec<N>,
    lo: &JointVec<N>,
    hi: &JointVec<N>,
    w: &[bool; N],
) -> (Option<f64>, Option<usize>) {
    let (mut smin, mut smax) = (0.0_f64, 1.0_f64);
    let mut critical = None;
    let mut crit_s = f64::INFINITY;
    for (i, ((((ai, bi), l), h), free)) in a
        .iter()
        .zip(b.iter())
        .zip(lo.iter())
        .zip(hi.iter())
        .zip(w.iter())
        .enumerate()
    {
        let (up, dn) = if *ai > 0.0 {
            ((h - bi) / ai, (l - bi) / ai)
        } else if *ai < 0.0 {
            ((l - bi) / ai, (h - bi) / ai)
        } else if bi >= l && bi <= h {
            (f64::INFINITY, f64::NEG_INFINITY)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        if *free && up < crit_s {
            crit_s = up;
            critical = Some(i);
        }
        smax = smax.min(up);
        smin = smin.max(dn);
    }
    let s = if smin <= smax && smax >= 0.0 {
        Some(smax)
    } else {
        None
    };
    (s, critical)
}

/// The SNS search of the module docs: `qdot` for the flange task `J qdot = u` (6 x N `j`, `u`
/// m/s and rad/s in b) with the null-space velocity `z` and the bounds `lo <= qdot <= hi`.
/// Errors as [`pseudo_inverse`] for the unsaturated Jacobian.
pub fn sns_velocity<const N: usize>(
    j: &Jacobian<N>,
    u: &Vec6,
    z: &JointVec<N>,
    lo: &JointVec<N>,
    hi: &JointVec<N>,
    lambda_sq: f64,
) -> Result<SnsResult<N>> {
    let zero = JointVec::<N>::zeros();
    for (attempt, zz) in [z, &zero].into_iter().enumerate() {
        let mut w = [true; N];
        let mut qn = JointVec::<N>::zeros();
        // the best scaled solution found so far: (s, qdot, mask)
        let mut best: Option<(f64, JointVec<N>, [bool; N])> = None;
        for _ in 0..=N {
            let (a, b) = match sns_parts(j, u, zz, &w, &qn, lambda_sq) {
                Ok(ab) => ab,
                // the free joints no longer span the task: stop saturating
                Err(e) if w.iter().any(|f| !f) => {
                    let _ = e;
                    break;
                }
                Err(e) => return Err(e),
            };
            let full = a + b;
            let inside = full
                .iter()
                .zip(lo.iter())
                .zip(hi.iter())
                .all(|((x, l), h)| x >= l && x <= h);
            if inside {
                return Ok(SnsResult {
                    qdot: full,
                    task_scale: 1.0,
                    saturated: w.map(|f| !f),
                    centring_dropped: attempt > 0,
                    clamped: false,
                });
            }
            let (s, critical) = max_scale(&a, &b, lo, hi, &w);
            if let Some(s) = s
                && best.as_ref().is_none_or(|(bs, _, _)| s > *bs)
            {
                best = Some((s, a * s + b, w));
            }
            // saturate the joint that limits the scale (or, if none, the worst violation)
            let k = critical.or_else(|| {
                full.iter()
                    .zip(lo.iter())
                    .zip(hi.iter())
                    .zip(w.iter())
                    .enumerate()
                    .filter(|(_, (_, free))| **free)
                    .map(|(i, (((x, l), h), _))| (i, (x - h).max(l - x)))
                    .max_by(|x, y| x.1.total_cmp(&y.1))
                    .map(|(i, _)| i)
            });
            let Some(k) = k else { break };
            let (Some(wk), Some(qk), Some(xk), Some(lk), Some(hk)) = (
                w.get_mut(k),
                qn.get_mut(k),
                full.get(k),
                lo.get(k),
                hi.get(k),
            ) else {
                break;
            };
            *wk = false;
            *qk = if xk > hk { *hk } else { *lk };
            if w.iter().filter(|f| **f).count() < 6 {
                break;
            }
        }
        if let Some((s, qdot, mask)) = best {
            let (qc, clamped) = clamp_to(&qdot, lo, hi);
            return Ok(SnsResult {
                qdot: qc,
                task_scale: s,
                saturated: mask.map(|f| !f),
                centring_dropped: attempt > 0,
                clamped,
            });
        }
    }
    // nothing fits even without the task: the bounds themselves
    let (qc, _) = clamp_to(&zero, lo, hi);
    Ok(SnsResult {
        qdot: qc,
        task_scale: 0.0,
        saturated: [false; N],
        centring_dropped: true,
        clamped: true,
    })
}

/// `clamp(x, lo, hi)` per joint and whether anything moved by more than 1e-12 rad/s.
fn clamp_to<const N: usize>(
    x: &JointVec<N>,
    lo: &JointVec<N>,
    hi: &JointVec<N>,
) -> (JointVec<N>, bool) {
    let mut out = *x;
    let mut moved = false;
    for ((o, l), h) in out.iter_mut().zip(lo.iter()).zip(hi.iter()) {
        let c = o.max(*l).min(*h);
        moved |= (c - *o).abs() > 1e-12;
        *o = c;
    }
    (out, moved)
}

/// The redundant kinematic law (see the module docs): measurement as the 6-joint
/// [`VisualChain`](super::VisualChain), flange task by minimum norm, joint centring in the
/// null space, joint limits by saturation in the null space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantLaw<const N: usize> {
    model: VccModel,
    chain: Chain<N>,
    base: Pose,
    mount: Pose,
    opts: ChainOptions,
    j_w: Mat3,
    j_w_inv: Mat3,
    cfg: RedundantConfig<N>,
    diag: RedundantDiagnostics<N>,
}

impl<const N: usize> RedundantLaw<N> {
    /// A law for `chain` with base `T_0b` (`base`, frame 0), the marker `mount`, the visual
    /// options `opts` (`J_w`, frame, error, `ysign`, guard) and `cfg`. Errors:
    /// [`Error::InvalidParameter`] for bad gains, margins or options, [`Error::NoPaperFrame`]
    /// as [`VisualChain::new`](super::VisualChain::new).
    pub fn new(
        model: VccModel,
        chain: Chain<N>,
        base: Pose,
        mount: MarkerMount,
        opts: ChainOptions,
        cfg: RedundantConfig<N>,
    ) -> Result<Self> {
        let base = Pose::new(base.r, base.t)?;
        let mount = Pose::new(mount.rot_fo, mount.r_fo)?;
        finite(&cfg.k_p)?;
        finite(&cfg.margin)?;
        finite(&cfg.speed_limit)?;
        let g = &opts.guard;
        let guard_ok = g.max_cond.is_finite()
            && g.dls_cond.is_finite()
            && g.dls_damping.is_finite()
            && g.dls_cond >= 1.0
            && g.max_cond >= g.dls_cond
            && g.dls_damping >= 0.0;
        let lim = chain.position_limits();
        let margins_ok = cfg
            .margin
            .iter()
            .zip(lim.max.iter().zip(lim.min.iter()))
            .all(|(m, (hi, lo))| *m >= 0.0 && 2.0 * m < hi - lo);
        let ok = cfg.k_p.iter().all(|k| *k > 0.0)
            && cfg.k_c.is_finite()
            && cfg.k_c >= 0.0
            && cfg.k_lim.is_finite()
            && cfg.k_lim > 0.0
            && cfg.speed_limit.iter().all(|v| *v > 0.0)
            && margins_ok
            && guard_ok
            && (opts.ysign == 1.0 || opts.ysign == -1.0)
            && N >= 6;
        if !ok {
            return Err(Error::InvalidParameter);
        }
        let j_w = model.j_w(opts.jw)?;
        let j_w_inv = Lu::<3>::new(&j_w)?.inverse();
        Ok(Self {
            model,
            chain,
            base,
            mount,
            opts,
            j_w,
            j_w_inv,
            cfg,
            diag: RedundantDiagnostics::default(),
        })
    }

    /// The robot model.
    pub fn chain(&self) -> &Chain<N> {
        &self.chain
    }

    /// The configuration.
    pub fn config(&self) -> &RedundantConfig<N> {
        &self.cfg
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &RedundantDiagnostics<N> {
        &self.diag
    }

    /// The marker pose `T_0o = T_0b T_bf(q) T_fo` in frame 0.
    pub fn marker_pose(&self, q: &JointVec<N>) -> Result<Pose> {
        let f = self.chain.flange(q)?;
        Ok(self.base.compose(&f).compose(&self.mount))
    }

    /// The visual error of `f` against `reference` after the §2.4 checks (as
    /// [`VisualChain::measure`](super::VisualChain::measure)).
    pub fn measure(
        &self,
        f: &MarkerFeatures,
        reference: &VisualReference,
    ) -> Result<VisualMeasurement> {
        super::visual_chain::measure_visual(&self.model, &self.opts, f, reference)
    }

    /// The flange twist `u = Ad^-1 J_img^-1 w_s` (m/s, rad/s, base frame b) that makes the
    /// visual velocity `w_s` (px/s, rad/s), at the marker lever `R_bf r_fo` (m, b).
    fn flange_twist(&self, j_x: &Mat3, lever: &Vec3, w_s: &Vec6) -> Result<Vec6> {
        let lin = Lu::<3>::new(j_x)?.solve(&w_s.fixed_rows::<3>(0).into_owned());
        let ang = self.j_w_inv * w_s.fixed_rows::<3>(3);
        let rt = self.base.r.transpose();
        let zw = rt * ang;
        let zv = rt * lin + lever.cross(&zw);
        Ok(Vec6::new(zv.x, zv.y, zv.z, zw.x, zw.y, zw.z))
    }

    /// `J_s qdot` (px/s, rad/s) for joint velocities `qdot` at `q`, with `J_X` evaluated at
    /// `p_o` (m, frame 0): the visual velocity the joints produce.
    pub fn visual_velocity(&self, q: &JointVec<N>, p_o: &Vec3, qdot: &JointVec<N>) -> Result<Vec6> {
        let j_x = self.model.jacobian(p_o)?;
        let fr = self.chain.link_frames(q)?;
        let lever = fr.flange().r * self.mount.t;
        let tw = self.chain.jacobian_of_link_frames(&fr) * qdot;
        let xv = tw.fixed_rows::<3>(0).into_owned();
        let xw = tw.fixed_rows::<3>(3).into_owned();
        let v = self.base.r * (xv + xw.cross(&lever));
        let w = self.base.r * xw;
        let a = j_x * v;
        let b = self.j_w * w;
        Ok(Vec6::new(a.x, a.y, a.z, b.x, b.y, b.z))
    }

    /// One tick from the features, the joint state `q` (rad) and the reference: the joint
    /// velocity command (rad/s) of the module docs, inside the velocity bounds. Errors as
    /// [`RedundantLaw::measure`], [`Error::RobotSingular`] above the guard's `max_cond`; the
    /// caller then commands zero.
    pub fn step(
        &mut self,
        features: &MarkerFeatures,
        q: &JointVec<N>,
        reference: &VisualReference,
    ) -> Result<JointVec<N>> {
        finite(q)?;
        finite(&reference.dw)?;
        let m = self.measure(features, reference)?;
        let fr = self.chain.link_frames(q)?;
        let j = self.chain.jacobian_of_link_frames(&fr);
        let lever = fr.flange().r * self.mount.t;
        let cond_j = cond_6xn(&j)?;
        if !(cond_j <= self.opts.guard.max_cond) {
            return Err(Error::RobotSingular { cond: cond_j });
        }
        let lambda_sq = self.opts.guard.lambda_sq(cond_j);
        let w_s = reference.dw - self.cfg.k_p.component_mul(&m.e);
        let u = self.flange_twist(&m.j_x, &lever, &w_s)?;
        let z = centring_velocity(&self.chain, q, self.cfg.k_c);
        let (lo, hi) = velocity_bounds(&self.chain, q, &self.cfg);
        let r = sns_velocity(&j, &u, &z, &lo, &hi, lambda_sq)?;
        finite(&r.qdot)?;
        self.diag = RedundantDiagnostics {
            e: m.e,
            xs: m.xs,
            cond_j,
            damped: lambda_sq > 0.0,
            task_scale: r.task_scale,
            saturated: r.saturated,
            centring_dropped: r.centring_dropped,
            clamped: r.clamped,
        };
        Ok(r.qdot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j7() -> Jacobian<7> {
        Jacobian::<7>::from_fn(|r, c| {
            libm::sin((r * 7 + c) as f64 * 0.37 + 0.1) + if r == c { 1.0 } else { 0.0 }
        })
    }

    #[test]
    fn null_projector_annihilates_the_task() {
        let j = j7();
        let p = pseudo_inverse(&j, 0.0).unwrap();
        let z = JointVec::<7>::from_fn(|i, _| (i as f64) - 3.0);
        let n = null_projector(&j, &p) * z;
        assert!((j * n).norm() <= 1e-12 * z.norm(), "{}", (j * n).norm());
        // J J^+ = I
        assert!((j * p - Mat6::identity()).norm() < 1e-12);
    }

    #[test]
    fn sns_keeps_the_task_when_one_joint_saturates() {
        let j = j7();
        let p = pseudo_inverse(&j, 0.0).unwrap();
        let u = Vec6::new(0.1, -0.2, 0.05, 0.3, 0.0, -0.1);
        let free = p * u;
        // bound the joint with the largest |qdot| at half its free value
        let k = free.iamax();
        let mut lo = JointVec::<7>::repeat(-10.0);
        let mut hi = JointVec::<7>::repeat(10.0);
        if free[k] > 0.0 {
            hi[k] = 0.5 * free[k];
        } else {
            lo[k] = 0.5 * free[k];
        }
        let r = sns_velocity(&j, &u, &JointVec::<7>::zeros(), &lo, &hi, 0.0).unwrap();
        assert_eq!(r.saturated.iter().filter(|s| **s).count(), 1);
        assert!(r.saturated[k]);
        assert!(!r.clamped);
        assert_eq!(r.task_scale, 1.0);
        assert!((j * r.qdot - u).norm() < 1e-12);
        assert!((r.qdot[k] - 0.5 * free[k]).abs() < 1e-15);
    }

    #[test]
    fn sns_scales_the_task_when_the_bounds_are_tight() {
        let j = j7();
        let u = Vec6::new(1.0, -2.0, 0.5, 3.0, 0.0, -1.0);
        let lo = JointVec::<7>::repeat(-0.1);
        let hi = JointVec::<7>::repeat(0.1);
        let r = sns_velocity(&j, &u, &JointVec::<7>::zeros(), &lo, &hi, 0.0).unwrap();
        assert!(r.task_scale > 0.0 && r.task_scale < 1.0, "{}", r.task_scale);
        assert!(r.qdot.iter().all(|x| x.abs() <= 0.1 + 1e-15));
        if !r.clamped {
            // the direction of the task is kept
            assert!((j * r.qdot - u * r.task_scale).norm() < 1e-10);
        }
    }
}
