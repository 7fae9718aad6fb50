//! The robot visual Jacobian `J_s(q) = J_img Ad(q) J(q)` (docs/method.md §7, paper Sec V), its
//! guarded inverse, `Jdot_s qdot_r`, and the visual error `e = [X_s(o) - X_sd(o); e_w]`.
//!
//! **Frames.** Frame 0 is the rig frame; b is the robot base (DH {0}) with pose `T_0b =
//! (R_0b, t_0b)` in frame 0; f is the flange (DH {6}); the marker o sits at `r_fo` (m, flange
//! coordinates) with axes `R_fo` (defaults `(0, 0, 0.05)` m and `Rx(pi)`: the marker's `z_o` points
//! back into the flange, so its printed face looks along `z_f`).
//!
//! **Chain.** With `[v_f; w_f] = J(q) qdot` (flange twist in b, linear rows first) the marker
//! centre moves with `v_o = v_f + w_f x r`, `r = R_bf r_fo`, so the object twist of docs/method.md §1
//! in frame 0 is `[v_o; w_0] = Ad J qdot` with
//! `Ad = diag(R_0b, R_0b) [[I, -S(R_bf r_fo)], [0, I]]`, and `dW_s = J_img [v_o; w_0]` with
//! `J_img = blockdiag(J_X(p_o), J_w)`. The paper's `J_img R J(q)` omits `-S(R_bf r_fo)` (docs/method.md
//! §3 item 12): [`VisualChain::paper_printed_jacobian`] keeps it for the test that shows it wrong.
//!
//! **Guard.** `J_img` and `Ad` are always invertible when §2.4 holds, so `J_s^-1 x =
//! J^-1 Ad^-1 J_img^-1 x` is solved blockwise: `J_X` by LU after the §2.4 checks, `J_w^-1`
//! constant, `Ad^-1` in closed form, and `J(q)` by LU when `cond(J) <= dls_cond`, by damped least
//! squares `(J^T J + lambda^2 I)^-1 J^T` with `lambda^2 = d^2 (1 - (dls_cond/cond)^2)` inside the
//! band `dls_cond < cond <= max_cond`, and refused with [`Error::RobotSingular`] above it.

use crate::error::{Error, Result, finite};
use crate::linalg::{Lu, cond6};
use crate::orientation::{ErrorKind, FrameKind, checked_frame, orientation_error, visual_frame};
use crate::pose::Pose;
use crate::robot::{Chain, JOINTS, LinkFrames};
use crate::vcc::{JwOption, MarkerFeatures, VccModel};
use crate::{Mat3, Mat6, Vec3, Vec6};

/// Step of the central difference for `Jdot_s qdot_r`, s (docs/method.md §7 step 5).
pub const JDOT_STEP: f64 = 1e-4;

/// Where the marker sits on the flange (docs/method.md §7): `o` at `r_fo` (m, flange coordinates) and
/// axes `R_fo`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerMount {
    /// Marker centre in flange coordinates, m (default `(0, 0, 0.05)`).
    pub r_fo: Vec3,
    /// Marker axes in flange coordinates (default `Rx(pi) = diag(1, -1, -1)`).
    pub rot_fo: Mat3,
}

impl Default for MarkerMount {
    fn default() -> Self {
        Self {
            r_fo: Vec3::new(0.0, 0.0, 0.05),
            rot_fo: Mat3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        }
    }
}

/// The conditioning guard of `J(q)` (docs/method.md §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guard {
    /// `cond(J)` above which the inversion is refused with [`Error::RobotSingular`]
    /// (default 1e4, docs/method.md §7).
    pub max_cond: f64,
    /// `cond(J)` above which damped least squares replaces the exact solve (default 1e3).
    pub dls_cond: f64,
    /// Damping `d` reached at `cond -> inf` (default 0.02, in the units of the singular values of
    /// `J`: m for the linear rows, 1 for the angular rows).
    pub dls_damping: f64,
}

impl Default for Guard {
    fn default() -> Self {
        Self {
            max_cond: 1e4,
            dls_cond: 1e3,
            dls_damping: 0.02,
        }
    }
}

impl Guard {
    fn validate(&self) -> Result<()> {
        let v = [self.max_cond, self.dls_cond, self.dls_damping];
        if !v.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite);
        }
        if !(self.dls_cond >= 1.0 && self.max_cond >= self.dls_cond && self.dls_damping >= 0.0) {
            return Err(Error::InvalidParameter);
        }
        Ok(())
    }

    /// The DLS damping `lambda^2` for `cond(J) = c` (0 below the band).
    pub fn lambda_sq(&self, c: f64) -> f64 {
        if c <= self.dls_cond {
            0.0
        } else {
            let r = self.dls_cond / c;
            self.dls_damping * self.dls_damping * (1.0 - r * r)
        }
    }
}

/// Options of the visual chain: `J_w` (docs/method.md §4.1), the visual frame and orientation error
/// (§4.2, §4.3), the sign of the visual y axis and the guard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainOptions {
    /// The angular Jacobian (default `I`).
    pub jw: JwOption,
    /// How `R_s` is built (default the metric `tri` frame).
    pub frame: FrameKind,
    /// How `e_w` is formed (default the log error).
    pub error: ErrorKind,
    /// Sign of the visual y axis (`-1` = eq 15's `-y`, the default).
    pub ysign: f64,
    /// The conditioning guard of `J(q)`.
    pub guard: Guard,
}

impl Default for ChainOptions {
    fn default() -> Self {
        Self {
            jw: JwOption::Identity,
            frame: FrameKind::Tri,
            error: ErrorKind::Log,
            ysign: -1.0,
            guard: Guard::default(),
        }
    }
}

/// The desired visual trajectory at one instant: `X_sd(o)` (px), `R_sd`, `dW_sd` and `ddW_sd`
/// (px/s, rad/s; px/s^2, rad/s^2; docs/method.md §7 steps 2 and 5). Zero velocities for a static
/// target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualReference {
    /// Desired centre feature `X_sd(o)`, px.
    pub xs: Vec3,
    /// Desired visual frame `R_sd` (built like `R_s`).
    pub r_s: Mat3,
    /// `dW_sd`: desired visual velocity `[dX_sd/dt; w_d]`.
    pub dw: Vec6,
    /// `ddW_sd`: its derivative.
    pub ddw: Vec6,
}

impl VisualReference {
    /// A static reference (zero velocities) from desired features, `R_sd` built with the
    /// chain's frame kind.
    pub fn from_features(chain: &VisualChain, f: &MarkerFeatures) -> Result<Self> {
        Ok(Self {
            xs: f.centre,
            r_s: chain.visual_frame(f)?,
            dw: Vec6::zeros(),
            ddw: Vec6::zeros(),
        })
    }
}

/// What [`VisualChain::measure`] found in one set of features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualMeasurement {
    /// The visual error `e = [X_s(o) - X_sd(o); e_w]` (px, px, px, rad, rad, rad).
    pub e: Vec6,
    /// `X_s(o)`, px.
    pub xs: Vec3,
    /// The visual frame `R_s`.
    pub r_s: Mat3,
    /// Triangulated centre `p_o`, m, frame 0 (docs/method.md §2.3).
    pub p_o: Vec3,
    /// `J_X(p_o)`, px/m.
    pub j_x: Mat3,
    /// `cond(J_X(p_o))`.
    pub cond_jx: f64,
    /// Smallest left depth over o and the corners, m.
    pub min_depth: f64,
    /// Smallest virtual depth over o and the corners, m.
    pub min_virtual_depth: f64,
}

/// `J_s = J_img Ad J(q)` factorised for solving, after the guard (docs/method.md §7).
#[derive(Debug, Clone, Copy)]
pub struct JsFactor {
    j_x: Mat3,
    j_x_lu: Lu<3>,
    j_w: Mat3,
    j_w_inv: Mat3,
    r_0b: Mat3,
    lever: Vec3,
    j: Mat6,
    robot: Lu<6>,
    lambda_sq: f64,
    cond_j: f64,
}

impl JsFactor {
    /// `cond(J(q))`.
    pub fn cond_j(&self) -> f64 {
        self.cond_j
    }

    /// The DLS damping `lambda^2` in use (0 = exact inverse).
    pub fn lambda_sq(&self) -> f64 {
        self.lambda_sq
    }

    /// True if damped least squares is in use.
    pub fn damped(&self) -> bool {
        self.lambda_sq > 0.0
    }

    /// The object twist `[v_o; w_0]` (m/s, rad/s, frame 0) of joint velocities: `Ad J qdot`.
    pub fn twist(&self, qdot: &Vec6) -> Vec6 {
        ad_apply(&self.r_0b, &self.lever, &(self.j * qdot))
    }

    /// `J_s qdot = J_img Ad J qdot` (px/s, rad/s).
    pub fn apply(&self, qdot: &Vec6) -> Vec6 {
        img_apply(&self.j_x, &self.j_w, &self.twist(qdot))
    }

    /// The full matrix `J_s` (px/rad and rad/rad).
    pub fn matrix(&self) -> Mat6 {
        let mut m = Mat6::zeros();
        for (k, mut col) in m.column_iter_mut().enumerate() {
            let mut e = Vec6::zeros();
            if let Some(x) = e.get_mut(k) {
                *x = 1.0;
            }
            col.copy_from(&self.apply(&e));
        }
        m
    }

    /// `J_s^-1 w` (exact), or its damped least-squares version inside the guard's band.
    pub fn solve(&self, w: &Vec6) -> Vec6 {
        let lin = self.j_x_lu.solve(&w.fixed_rows::<3>(0).into_owned());
        let ang = self.j_w_inv * w.fixed_rows::<3>(3);
        // Ad^-1: x_w = R^T b, x_v = R^T a + r x x_w
        let rt = self.r_0b.transpose();
        let zw = rt * ang;
        let zv = rt * lin + self.lever.cross(&zw);
        let z = Vec6::new(zv.x, zv.y, zv.z, zw.x, zw.y, zw.z);
        if self.lambda_sq > 0.0 {
            self.robot.solve(&(self.j.transpose() * z))
        } else {
            self.robot.solve(&z)
        }
    }
}

/// `Ad x = [R (x_v + x_w x r); R x_w]`.
fn ad_apply(r_0b: &Mat3, lever: &Vec3, x: &Vec6) -> Vec6 {
    let xv = x.fixed_rows::<3>(0).into_owned();
    let xw = x.fixed_rows::<3>(3).into_owned();
    let v = r_0b * (xv + xw.cross(lever));
    let w = r_0b * xw;
    Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// `J_img u = [J_X u_v; J_w u_w]`.
fn img_apply(j_x: &Mat3, j_w: &Mat3, u: &Vec6) -> Vec6 {
    let a = j_x * u.fixed_rows::<3>(0);
    let b = j_w * u.fixed_rows::<3>(3);
    Vec6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// The visual chain of one robot seen by one stereo rig: VCC model, robot kinematics, base pose,
/// marker mount and options (docs/method.md §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualChain {
    model: VccModel,
    chain: Chain,
    base: Pose,
    mount: Pose,
    opts: ChainOptions,
    j_w: Mat3,
    j_w_inv: Mat3,
}

impl VisualChain {
    /// Builds the chain. `base` is `T_0b` (the robot base in frame 0). Errors:
    /// [`Error::InvalidParameter`] for a bad rotation, `ysign` other than +-1 or a bad guard;
    /// [`Error::NoPaperFrame`] if the `J_w` option needs a paper frame the rig lacks.
    pub fn new(
        model: VccModel,
        chain: Chain,
        base: Pose,
        mount: MarkerMount,
        opts: ChainOptions,
    ) -> Result<Self> {
        let base = Pose::new(base.r, base.t)?;
        let mount = Pose::new(mount.rot_fo, mount.r_fo)?;
        opts.guard.validate()?;
        if !(opts.ysign == 1.0 || opts.ysign == -1.0) {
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
        })
    }

    /// The VCC model (the controller's, i.e. estimated, rig).
    pub fn model(&self) -> &VccModel {
        &self.model
    }

    /// The robot model used for kinematics (and, by the controller, for the regressor).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// `T_0b`, the robot base in frame 0.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// `T_fo`, the marker in flange coordinates.
    pub fn mount(&self) -> &Pose {
        &self.mount
    }

    /// The options.
    pub fn options(&self) -> &ChainOptions {
        &self.opts
    }

    /// `J_w`.
    pub fn j_w(&self) -> &Mat3 {
        &self.j_w
    }

    /// The marker pose `T_0o = T_0b T_bf(q) T_fo` in frame 0 (`t` = `p_o`, m; `r` = `R_0o`).
    pub fn marker_pose(&self, q: &Vec6) -> Result<Pose> {
        let f = self.chain.flange(q)?;
        Ok(self.base.compose(&f).compose(&self.mount))
    }

    /// The lever arm `R_bf r_fo` (m, base frame), the flange Jacobian `J(q)` and the frames.
    fn kinematics(&self, q: &Vec6) -> Result<(Vec3, Mat6)> {
        let frames = self.chain.forward_kinematics(q)?;
        let r_bf = frames.last().map_or(Mat3::identity(), |f| f.r);
        Ok((r_bf * self.mount.t, self.chain.jacobian_of_frames(&frames)))
    }

    /// `Ad J(q)`: joint velocities to the marker's object twist `[v_o; w_0]` (m/s, rad/s, frame 0).
    pub fn twist_jacobian(&self, q: &Vec6) -> Result<Mat6> {
        let (lever, j) = self.kinematics(q)?;
        let mut m = Mat6::zeros();
        for (mut c, jc) in m.column_iter_mut().zip(j.column_iter()) {
            c.copy_from(&ad_apply(&self.base.r, &lever, &jc.into_owned()));
        }
        Ok(m)
    }

    /// `J_s(q, p_o) = J_img(p_o) Ad(q) J(q)` (docs/method.md §7) with `J_X` evaluated at `p_o` (m,
    /// frame 0; the triangulated centre in the controller). Only the poles of `J_X` are checked
    /// here (`Z > 0`, `D > 0`); [`VisualChain::factor`] applies the full guard.
    pub fn jacobian(&self, q: &Vec6, p_o: &Vec3) -> Result<Mat6> {
        let j_x = self.model.jacobian(p_o)?;
        let t = self.twist_jacobian(q)?;
        let mut m = Mat6::zeros();
        for (mut c, tc) in m.column_iter_mut().zip(t.column_iter()) {
            c.copy_from(&img_apply(&j_x, &self.j_w, &tc.into_owned()));
        }
        Ok(m)
    }

    /// [`VisualChain::jacobian`] at the marker centre given by the kinematics, `p_o(q)`.
    pub fn jacobian_at(&self, q: &Vec6) -> Result<Mat6> {
        let p = self.marker_pose(q)?.t;
        self.jacobian(q, &p)
    }

    /// **Paper-printed, wrong** (docs/method.md §3 item 12): the paper's `J_img R J(q)` with
    /// `R = diag(R_0b, R_0b)` and no lever arm, i.e. the flange origin's velocity taken for the
    /// marker centre's. Kept only to show the error (a test checks it against finite differences).
    pub fn paper_printed_jacobian(&self, q: &Vec6, p_o: &Vec3) -> Result<Mat6> {
        let j_x = self.model.jacobian(p_o)?;
        let (_, j) = self.kinematics(q)?;
        let mut m = Mat6::zeros();
        for (mut c, jc) in m.column_iter_mut().zip(j.column_iter()) {
            let u = ad_apply(&self.base.r, &Vec3::zeros(), &jc.into_owned());
            c.copy_from(&img_apply(&j_x, &self.j_w, &u));
        }
        Ok(m)
    }

    /// `J_s(q, p_o) x` without forming the matrix.
    fn apply_at(&self, q: &Vec6, p_o: &Vec3, x: &Vec6) -> Result<Vec6> {
        let j_x = self.model.jacobian(p_o)?;
        let (lever, j) = self.kinematics(q)?;
        Ok(img_apply(
            &j_x,
            &self.j_w,
            &ad_apply(&self.base.r, &lever, &(j * x)),
        ))
    }

    /// `Jdot_s qdot_r = d/dh [J_s(q + h qdot, p_o + h pdot_o) qdot_r]` at `h = 0` by the central
    /// difference of docs/method.md §7 step 5 (`h` = [`JDOT_STEP`] = 1e-4 s), with `pdot_o` the linear
    /// part of `Ad J qdot` (m/s). Units px/s^2 and rad/s^2 per the units of `qdot_r`.
    pub fn jdot_qdot_r(&self, q: &Vec6, qdot: &Vec6, p_o: &Vec3, qdot_r: &Vec6) -> Result<Vec6> {
        finite(qdot)?;
        finite(qdot_r)?;
        let tw = self.twist_jacobian(q)? * qdot;
        let pdot = tw.fixed_rows::<3>(0).into_owned();
        self.jdot_with(q, qdot, p_o, &pdot, qdot_r)
    }

    fn jdot_with(
        &self,
        q: &Vec6,
        qdot: &Vec6,
        p_o: &Vec3,
        pdot: &Vec3,
        qdot_r: &Vec6,
    ) -> Result<Vec6> {
        let h = JDOT_STEP;
        let plus = self.apply_at(&(q + qdot * h), &(p_o + pdot * h), qdot_r)?;
        let minus = self.apply_at(&(q - qdot * h), &(p_o - pdot * h), qdot_r)?;
        Ok((plus - minus) / (2.0 * h))
    }

    /// [`VisualChain::apply_at`] without forming `J(q)`: the same result bit for bit
    /// ([`Chain::jacobian_mul`] sums the same products in the same order).
    fn apply_at_lean(&self, q: &Vec6, p_o: &Vec3, x: &Vec6) -> Result<Vec6> {
        let j_x = self.model.jacobian(p_o)?;
        let frames = self.chain.link_frames(q)?;
        let lever = frames.flange().r * self.mount.t;
        let jx = self.chain.jacobian_mul(&frames, x);
        Ok(img_apply(
            &j_x,
            &self.j_w,
            &ad_apply(&self.base.r, &lever, &jx),
        ))
    }

    /// `Jdot_s qdot_r` of [`VisualChain::jdot_factored`] (the same central difference, bit for
    /// bit) with the lean evaluation of `J_s x` ([`VisualChain::apply_at_lean`]).
    pub(crate) fn jdot_factored_lean(
        &self,
        fac: &JsFactor,
        q: &Vec6,
        qdot: &Vec6,
        p_o: &Vec3,
        qdot_r: &Vec6,
    ) -> Result<Vec6> {
        let tw = fac.twist(qdot);
        let pdot = tw.fixed_rows::<3>(0).into_owned();
        let h = JDOT_STEP;
        let plus = self.apply_at_lean(&(q + qdot * h), &(p_o + pdot * h), qdot_r)?;
        let minus = self.apply_at_lean(&(q - qdot * h), &(p_o - pdot * h), qdot_r)?;
        Ok((plus - minus) / (2.0 * h))
    }

    /// `Jdot_s qdot_r` with the robot part `d/dt [Ad(q) J(q)] qdot_r` **analytic**
    /// ([`Chain::jacobian_dot_mul`] and `d/dt (R_bf r_fo) = w_f x R_bf r_fo`, one forward
    /// kinematics) and only `d/dt J_X(p_o)` by the central difference of
    /// [`VisualChain::jdot_qdot_r`] (`J_X` at `p_o +- h pdot_o`, no kinematics). Not bit-equal to
    /// [`VisualChain::jdot_qdot_r`]: that one also carries the `O(h^2)` truncation error of the
    /// difference through `J(q +- h qdot)` (about 1e-9 relative here). Not used by the
    /// controller's step (which keeps the central difference, to match the earlier step to 1e-12);
    /// units as [`VisualChain::jdot_qdot_r`].
    pub fn jdot_qdot_r_analytic(
        &self,
        q: &Vec6,
        qdot: &Vec6,
        p_o: &Vec3,
        qdot_r: &Vec6,
    ) -> Result<Vec6> {
        finite(qdot)?;
        finite(qdot_r)?;
        let frames = self.chain.link_frames(q)?;
        let lever = frames.flange().r * self.mount.t;
        let tw = self.chain.jacobian_mul(&frames, qdot);
        let w_f = tw.fixed_rows::<3>(3).into_owned();
        let pdot = ad_apply(&self.base.r, &lever, &tw)
            .fixed_rows::<3>(0)
            .into_owned();
        let u = self.chain.jacobian_mul(&frames, qdot_r);
        let du = self.chain.jacobian_dot_mul(&frames, qdot, qdot_r);
        let (u_v, u_w) = (
            u.fixed_rows::<3>(0).into_owned(),
            u.fixed_rows::<3>(3).into_owned(),
        );
        let (du_v, du_w) = (
            du.fixed_rows::<3>(0).into_owned(),
            du.fixed_rows::<3>(3).into_owned(),
        );
        let r = &self.base.r;
        // Ad u = [R (u_v + u_w x lever); R u_w] and its time derivative
        let a_v = r * (u_v + u_w.cross(&lever));
        let da_v = r * (du_v + du_w.cross(&lever) + u_w.cross(&w_f.cross(&lever)));
        let da_w = r * du_w;
        let h = JDOT_STEP;
        let djx = (self.model.jacobian(&(p_o + pdot * h))?
            - self.model.jacobian(&(p_o - pdot * h))?)
            / (2.0 * h);
        let j_x = self.model.jacobian(p_o)?;
        let lin = djx * a_v + j_x * da_v;
        let ang = self.j_w * da_w;
        Ok(Vec6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
    }

    /// The visual frame `R_s` of a set of features (docs/method.md §4.2, the chain's frame kind).
    pub fn visual_frame(&self, f: &MarkerFeatures) -> Result<Mat3> {
        visual_frame(&self.model, f, self.opts.frame, self.opts.ysign)
    }

    /// Measures the visual error `e = [X_s(o) - X_sd(o); e_w]` (docs/method.md §7 step 1) after the
    /// §2.4 checks of o and of every corner (depth margins, `cond(J_X(p_o)) <= max_cond`).
    pub fn measure(
        &self,
        f: &MarkerFeatures,
        reference: &VisualReference,
    ) -> Result<VisualMeasurement> {
        measure_visual(&self.model, &self.opts, f, reference)
    }

    /// Factorises `J_s(q, p_o)` after the guard: the §2.4 checks of `J_X(p_o)` and the band on
    /// `cond(J(q))` (see the module documentation). [`Error::RobotSingular`] above `max_cond`.
    pub fn factor(&self, q: &Vec6, p_o: &Vec3) -> Result<JsFactor> {
        let (j_x, _) = self.model.jacobian_checked(p_o)?;
        self.factor_with(q, &j_x)
    }

    /// [`VisualChain::factor`] with `J_X` already checked.
    pub(crate) fn factor_with(&self, q: &Vec6, j_x: &Mat3) -> Result<JsFactor> {
        let (lever, j) = self.kinematics(q)?;
        self.factor_parts(lever, j, j_x)
    }

    /// [`VisualChain::factor_with`] from the link frames of `q` already computed
    /// ([`Chain::link_frames`]): the same factor bit for bit.
    pub(crate) fn factor_with_frames(
        &self,
        frames: &LinkFrames<JOINTS>,
        j_x: &Mat3,
    ) -> Result<JsFactor> {
        let lever = frames.flange().r * self.mount.t;
        let j = self.chain.jacobian_of_link_frames(frames);
        self.factor_parts(lever, j, j_x)
    }

    fn factor_parts(&self, lever: Vec3, j: Mat6, j_x: &Mat3) -> Result<JsFactor> {
        // The 6x6 SVD behind cond6 is the most expensive part of a control tick. The Frobenius
        // bound cond_F = ||J||_F ||J^-1||_F >= cond_2 (and <= 6 cond_2) comes from the LU that
        // the exact solve needs anyway: when it is inside the exact-solve region, cond_2 is too,
        // and the SVD is skipped (cond_j then reports the bound).
        let lu = Lu::<6>::new(&j).ok();
        let bound = lu
            .as_ref()
            .map_or(f64::INFINITY, |lu| j.norm() * lu.inverse().norm());
        let (cond_j, exact_lu) = match lu {
            Some(lu) if bound <= self.opts.guard.dls_cond => (bound, Some(lu)),
            _ => (cond6(&j)?, None),
        };
        if !(cond_j <= self.opts.guard.max_cond) {
            return Err(Error::RobotSingular { cond: cond_j });
        }
        let lambda_sq = self.opts.guard.lambda_sq(cond_j);
        let robot = match exact_lu {
            Some(lu) if lambda_sq == 0.0 => lu,
            _ if lambda_sq > 0.0 => {
                Lu::<6>::new(&(j.transpose() * j + Mat6::identity() * lambda_sq))?
            }
            _ => Lu::<6>::new(&j)?,
        };
        Ok(JsFactor {
            j_x: *j_x,
            j_x_lu: Lu::<3>::new(j_x)?,
            j_w: self.j_w,
            j_w_inv: self.j_w_inv,
            r_0b: self.base.r,
            lever,
            j,
            robot,
            lambda_sq,
            cond_j,
        })
    }

    /// `Jdot_s qdot_r` reusing a factor's twist map (see [`VisualChain::jdot_qdot_r`]); the
    /// reference of [`VisualChain::jdot_factored_lean`].
    #[cfg(test)]
    pub(crate) fn jdot_factored(
        &self,
        fac: &JsFactor,
        q: &Vec6,
        qdot: &Vec6,
        p_o: &Vec3,
        qdot_r: &Vec6,
    ) -> Result<Vec6> {
        let tw = fac.twist(qdot);
        let pdot = tw.fixed_rows::<3>(0).into_owned();
        self.jdot_with(q, qdot, p_o, &pdot, qdot_r)
    }
}

/// The visual error `e = [X_s(o) - X_sd(o); e_w]` of `f` against `reference` (docs/method.md §7
/// step 1) after the §2.4 checks of o and of every corner, with the frame and orientation error
/// of `opts`: the measurement step shared by [`VisualChain::measure`] and the redundant law.
pub(crate) fn measure_visual(
    model: &VccModel,
    opts: &ChainOptions,
    f: &MarkerFeatures,
    reference: &VisualReference,
) -> Result<VisualMeasurement> {
    finite(&reference.xs)?;
    let m = model.check_marker(f)?;
    let r_s = checked_frame(model, f, &m, opts.frame, opts.ysign)?;
    let e_w = orientation_error(opts.error, &r_s, &reference.r_s)?;
    let e_p = f.centre - reference.xs;
    Ok(VisualMeasurement {
        e: Vec6::new(e_p.x, e_p.y, e_p.z, e_w.x, e_w.y, e_w.z),
        xs: f.centre,
        r_s,
        p_o: m.p_o,
        j_x: m.j_x,
        cond_jx: m.check.cond,
        min_depth: m.min_depth,
        min_virtual_depth: m.min_virtual_depth,
    })
}
