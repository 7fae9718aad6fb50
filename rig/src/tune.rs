//! The virtual camera chosen for the rig, and the rig checked before the loop servoes
//! (docs/method.md §2.1 "R_vl is a free design parameter", §2.4).
//!
//! **The workspace box.** An axis-aligned box of frame 0 ([`WorkspaceBox`], m) sampled on a
//! regular grid of [`SAMPLES_PER_AXIS`]^3 points, corners included ([`sample_points`]). Which box a
//! rig is checked over is [`workspace_of`]: the rig file's `[workspace]` table; else, for the
//! built-in rigs (and files named `o`, `a`, `tripod`), their Monte Carlo box of docs/method.md §9;
//! else [`DEFAULT_HALF_SIZE`] = ±0.1 m around
//! [`vcc_core::robot::placement::workspace_centre`].
//!
//! **Conditioning over the box** ([`conditioning`]): at every sample the checks of
//! docs/method.md §2.4 with the default [`Limits`] (depths `>= 0.05` m in both cameras, virtual
//! depth `D >= 0.02` m, `cond(J_X) <= 1e6`, the 2-norm condition number of
//! [`VccModel::jacobian_checked`], the same number the controller and vcc-rt's supervisor use):
//! the fraction of valid samples and the nearest-rank p50 / p95 / max of `cond(J_X)` over the
//! valid ones.
//!
//! **Tuning** ([`tune`]): the rotation `R_vl` that minimises the worst `cond(J_X)` over the
//! samples subject to `D >= margin` (default [`DEFAULT_MARGIN`] = 0.10 m, the Monte Carlo
//! acceptance margin) and `cond(J_X) <= 1e6` at every sample. `R_vl = Rz(phi) Ry(theta) Rz(psi)`:
//! `(theta, psi)` choose the virtual optical axis (the third row of `R_vl`, in left-camera axes)
//! and `phi` the roll about it. A coarse grid (15 deg in `theta`, 30 deg in `phi` and `psi`) on a
//! 3x3x3 sub-grid of the box; Nelder-Mead on a rotation vector `w` (`R_vl = exp(S(w)) R_0`)
//! on a 4x4x4 sub-grid from the four best grid rotations and the current one; Nelder-Mead on the
//! full grid from the best of those. Infeasible rotations cost
//! `1e12` plus the summed violation, so the search is driven back into the feasible set.
//! Of a rotation and the same one rolled by 180 deg about the virtual optical axis (equal
//! `cond(J_X)` with zero virtual skew) the one closer to the identity is kept.
//! Deterministic; a few tenths of a second in release. The angles are rounded to 0.001 deg (what
//! a rig file stores); the reported figures are those of the rounded rotation.
//!
//! **The check** ([`check_rig`]): the conditioning over the box, the goal's `cond(J_X)` when a
//! goal is known, and a [`Recommendation`] against a conditioning limit (vcc-rt's
//! `safety.cond_enter`, default [`DEFAULT_COND_ENTER`] = 500): VCC, tune the virtual camera,
//! or classical IBVS. `vcc rig check` and `vcc-rt --check` print the same [`CheckReport`].

use std::fmt;

use vcc_core::camera::StereoRig;
use vcc_core::marker::SquareMarker;
use vcc_core::pose::Pose;
use vcc_core::rigs::{RigSetup, WorkspaceBox, builtin_workspace};
use vcc_core::robot::placement::workspace_centre;
use vcc_core::so3::{angle, exp, rotation_from_zyz, rz, zyz_from_rotation};
use vcc_core::vcc::{Limits, VccModel};
use vcc_core::{Mat3, Vec3};

use crate::error::{Error, Result};
use crate::file::{RigDocument, VirtualCameraSource};

/// Samples per axis of the box grid (corners included): 7^3 = 343 points.
pub const SAMPLES_PER_AXIS: usize = 7;
/// Samples per axis of the coarse grid of the first search stage: 3^3 = 27 points.
const COARSE_SAMPLES_PER_AXIS: usize = 3;
/// Samples per axis of the grid of the second search stage: 4^3 = 64 points.
const MID_SAMPLES_PER_AXIS: usize = 4;
/// Half-width of the default box around the workspace centre of a rig without a declared
/// workspace, m (each axis).
pub const DEFAULT_HALF_SIZE: f64 = 0.1;
/// Default smallest virtual depth `D` kept at every sample by [`tune`], m (the margin of the Monte
/// Carlo acceptance test, docs/method.md §9).
pub const DEFAULT_MARGIN: f64 = 0.10;
/// Default conditioning limit of the recommendation: vcc-rt's default `safety.cond_enter`.
pub const DEFAULT_COND_ENTER: f64 = 500.0;
/// Cost of a rotation that violates a constraint at some sample (plus the violation).
const INFEASIBLE: f64 = 1e12;

/// Where a workspace box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkspaceSource {
    /// Given on the command line (`--box`).
    Given,
    /// The rig file's `[workspace]` table.
    Declared,
    /// The Monte Carlo box of a built-in rig (docs/method.md §9).
    Builtin,
    /// [`DEFAULT_HALF_SIZE`] around the rig's workspace centre.
    Default,
}

impl WorkspaceSource {
    /// A short description for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Given => "given with --box",
            Self::Declared => "the rig file's [workspace]",
            Self::Builtin => "the built-in Monte Carlo box of docs/method.md §9",
            Self::Default => "default: +-0.1 m around the rig's workspace centre",
        }
    }
}

/// The default box of a rig without a declared workspace: the Monte Carlo box for the names `o`,
/// `a`, `tripod`, else ±[`DEFAULT_HALF_SIZE`] around
/// [`vcc_core::robot::placement::workspace_centre`] (m, frame 0).
pub fn default_workspace(name: &str, setup: &RigSetup) -> (WorkspaceBox, WorkspaceSource) {
    match builtin_workspace(name) {
        Some(b) => (b, WorkspaceSource::Builtin),
        None => (
            WorkspaceBox {
                centre: workspace_centre(name, setup),
                half: Vec3::repeat(DEFAULT_HALF_SIZE),
            },
            WorkspaceSource::Default,
        ),
    }
}

/// The box a rig is checked and tuned over: its declared `[workspace]`, else
/// [`default_workspace`].
pub fn workspace_of(doc: &RigDocument) -> (WorkspaceBox, WorkspaceSource) {
    match doc.workspace {
        Some(b) => (b, WorkspaceSource::Declared),
        None => default_workspace(&doc.name, &doc.setup),
    }
}

/// A regular grid of `n` points per axis over the box, corners included (`n = 1`: the centre),
/// x fastest. m, frame 0.
pub fn sample_points(b: &WorkspaceBox, n: usize) -> Vec<Vec3> {
    let t = |i: usize| {
        if n <= 1 {
            0.0
        } else {
            2.0 * i as f64 / (n - 1) as f64 - 1.0
        }
    };
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                v.push(b.centre + b.half.component_mul(&Vec3::new(t(i), t(j), t(k))));
            }
        }
    }
    v
}

/// Counts of the samples that fail the checks of docs/method.md §2.4, by cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InvalidCounts {
    /// Depth below 0.05 m in the left or the right camera.
    pub behind_camera: usize,
    /// Virtual depth `D` below 0.02 m (at or beyond the virtual focal plane).
    pub beyond_virtual_plane: usize,
    /// `cond(J_X) > 1e6` or singular.
    pub ill_conditioned: usize,
    /// Any other failure (non-finite numbers).
    pub other: usize,
}

impl InvalidCounts {
    /// All invalid samples.
    pub fn total(&self) -> usize {
        self.behind_camera + self.beyond_virtual_plane + self.ill_conditioned + self.other
    }
}

/// `cond(J_X)` and validity over the samples of a box (docs/method.md §2.4, default [`Limits`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxConditioning {
    /// Samples evaluated.
    pub samples: usize,
    /// Samples where `J_X` is valid.
    pub valid: usize,
    /// The invalid samples by cause.
    pub invalid: InvalidCounts,
    /// Median `cond(J_X)` over the valid samples (nearest rank; NaN if none is valid).
    pub cond_p50: f64,
    /// 95th percentile of `cond(J_X)` over the valid samples (nearest rank; NaN if none).
    pub cond_p95: f64,
    /// Largest `cond(J_X)` over the valid samples (NaN if none).
    pub cond_max: f64,
    /// Where the largest `cond(J_X)` is, m, frame 0.
    pub worst_point: Option<Vec3>,
    /// Smallest virtual depth `D` over all samples, m.
    pub min_virtual_depth: f64,
    /// The conditioning limit of [`BoxConditioning::within_limit`].
    pub limit: f64,
    /// Samples where `J_X` is valid with `cond(J_X) <= limit` (where vcc-rt's supervisor, with
    /// `safety.cond_enter = limit`, would servo rather than hold).
    pub within_limit: usize,
}

impl BoxConditioning {
    /// Fraction of the samples where `J_X` is valid, in [0, 1].
    pub fn valid_fraction(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            self.valid as f64 / self.samples as f64
        }
    }

    /// Fraction of the samples where `J_X` is valid with `cond(J_X) <= limit`, in [0, 1].
    pub fn within_limit_fraction(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            self.within_limit as f64 / self.samples as f64
        }
    }

    /// True if `J_X` is valid at every sample.
    pub fn all_valid(&self) -> bool {
        self.samples > 0 && self.valid == self.samples
    }

    /// The worst `cond(J_X)` over the box: [`BoxConditioning::cond_max`] if every sample is valid,
    /// infinity otherwise.
    pub fn worst(&self) -> f64 {
        if self.all_valid() {
            self.cond_max
        } else {
            f64::INFINITY
        }
    }
}

/// Nearest-rank percentile of a sorted, non-empty slice (NaN if empty).
fn percentile_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((q / 100.0) * v.len() as f64).ceil() as usize;
    v.get(rank.clamp(1, v.len()) - 1)
        .copied()
        .unwrap_or(f64::NAN)
}

/// The conditioning of `J_X` over `points` (m, frame 0) for the rig with virtual rotation `r_vl`,
/// with the default [`Limits`] of docs/method.md §2.4; `limit` is the conditioning limit counted
/// in [`BoxConditioning::within_limit`].
///
/// Errors: [`Error::Rejected`] if the VCC model cannot be built with this `r_vl` (not a rotation,
/// or a degenerate rig: the baseline along the virtual y axis).
pub fn conditioning(
    rig: &StereoRig,
    r_vl: &Mat3,
    points: &[Vec3],
    limit: f64,
) -> Result<BoxConditioning> {
    let model = VccModel::new(*rig, *r_vl, Limits::default()).map_err(|cause| Error::Rejected {
        field: "virtual_camera".to_owned(),
        message: "the VCC model cannot be built with this R_vl".to_owned(),
        cause,
    })?;
    let mut conds = Vec::with_capacity(points.len());
    let mut invalid = InvalidCounts::default();
    let mut worst_point = None;
    let mut worst = f64::NEG_INFINITY;
    let mut min_d = f64::INFINITY;
    for p in points {
        min_d = min_d.min(model.virtual_depth(p));
        match model.jacobian_checked(p) {
            Ok((_, chk)) => {
                if chk.cond > worst {
                    worst = chk.cond;
                    worst_point = Some(*p);
                }
                conds.push(chk.cond);
            }
            Err(vcc_core::Error::BehindCamera { .. }) => invalid.behind_camera += 1,
            Err(vcc_core::Error::BeyondVirtualFocalPlane { .. }) => {
                invalid.beyond_virtual_plane += 1;
            }
            Err(vcc_core::Error::IllConditioned { .. }) => invalid.ill_conditioned += 1,
            Err(_) => invalid.other += 1,
        }
    }
    conds.sort_by(f64::total_cmp);
    Ok(BoxConditioning {
        samples: points.len(),
        valid: conds.len(),
        invalid,
        cond_p50: percentile_sorted(&conds, 50.0),
        cond_p95: percentile_sorted(&conds, 95.0),
        cond_max: conds.last().copied().unwrap_or(f64::NAN),
        worst_point,
        min_virtual_depth: min_d,
        limit,
        within_limit: conds.iter().filter(|c| **c <= limit).count(),
    })
}

/// The cost of a rotation in the search: the worst `cond(J_X)` over the samples when every
/// sample has `D >= margin` and a valid `J_X`, else [`INFEASIBLE`] plus the summed violation.
struct Objective<'a> {
    rig: &'a StereoRig,
    limits: Limits,
    evaluations: std::cell::Cell<usize>,
}

impl Objective<'_> {
    fn cost(&self, r_vl: &Mat3, points: &[Vec3]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        let Ok(model) = VccModel::new(*self.rig, *r_vl, self.limits) else {
            return 10.0 * INFEASIBLE;
        };
        let margin = self.limits.min_virtual_depth;
        let mut worst: f64 = 1.0;
        let mut violation = 0.0;
        for p in points {
            let d = model.virtual_depth(p);
            if !(d >= margin) {
                violation += if d.is_finite() { margin - d } else { 1.0 };
                continue;
            }
            match model.jacobian_checked(p) {
                Ok((_, chk)) => worst = worst.max(chk.cond),
                Err(_) => violation += 1.0,
            }
        }
        if violation > 0.0 {
            INFEASIBLE + violation
        } else {
            worst
        }
    }
}

/// Nelder-Mead minimisation of `f` over R^3 from `x0` with initial simplex step `step`; stops
/// when every vertex is within `tol` of the best (max norm) or after `max_evals` evaluations.
/// Returns the best point and its value.
fn nelder_mead(
    f: &dyn Fn(&Vec3) -> f64,
    x0: Vec3,
    step: f64,
    tol: f64,
    max_evals: usize,
) -> (Vec3, f64) {
    let mut s: Vec<(Vec3, f64)> = Vec::with_capacity(4);
    s.push((x0, f(&x0)));
    for k in 0..3 {
        let mut x = x0;
        x[k] += step;
        s.push((x, f(&x)));
    }
    let mut evals = 4;
    while evals < max_evals {
        s.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (s[0], s[3]);
        let spread = s
            .iter()
            .map(|(x, _)| (x - best.0).amax())
            .fold(0.0, f64::max);
        if spread < tol {
            break;
        }
        let centroid = (s[0].0 + s[1].0 + s[2].0) / 3.0;
        let xr = centroid + (centroid - worst.0);
        let fr = f(&xr);
        evals += 1;
        if fr < s[0].1 {
            let xe = centroid + (centroid - worst.0) * 2.0;
            let fe = f(&xe);
            evals += 1;
            s[3] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < s[2].1 {
            s[3] = (xr, fr);
        } else {
            let xc = if fr < worst.1 {
                centroid + (xr - centroid) * 0.5
            } else {
                centroid + (worst.0 - centroid) * 0.5
            };
            let fc = f(&xc);
            evals += 1;
            if fc < worst.1.min(fr) {
                s[3] = (xc, fc);
            } else {
                for v in s.iter_mut().skip(1) {
                    v.0 = best.0 + (v.0 - best.0) * 0.5;
                    v.1 = f(&v.0);
                    evals += 1;
                }
            }
        }
    }
    s.sort_by(|a, b| a.1.total_cmp(&b.1));
    s[0]
}

/// The outcome of [`tune`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuned {
    /// The tuned `R_vl` (rows: the virtual camera's axes in left-camera axes), exactly the
    /// rotation that [`Tuned::zyz_deg`] gives.
    pub r_vl: Mat3,
    /// `R_vl = Rz(phi) Ry(theta) Rz(psi)`, `(phi, theta, psi)` in deg rounded to 0.001 deg (what a
    /// rig file's `[virtual_camera] zyz_deg` holds).
    pub zyz_deg: [f64; 3],
    /// The conditioning over the box with the rig's current `R_vl` (limit
    /// [`DEFAULT_COND_ENTER`]).
    pub before: BoxConditioning,
    /// The conditioning over the box with the tuned `R_vl` (limit [`DEFAULT_COND_ENTER`]).
    pub after: BoxConditioning,
    /// The margin on `D` that was kept, m.
    pub margin: f64,
    /// True if the current `R_vl` was kept (no feasible rotation does better).
    pub kept_current: bool,
    /// Evaluations of the cost (each over up to [`SAMPLES_PER_AXIS`]^3 samples).
    pub evaluations: usize,
}

fn rounded_zyz_deg(r: &Mat3) -> [f64; 3] {
    let a = zyz_from_rotation(r);
    [a.x, a.y, a.z].map(|x| {
        let d = (x.to_degrees() * 1000.0).round() / 1000.0;
        if d == 0.0 { 0.0 } else { d }
    })
}

fn rotation_of_zyz_deg(a: &[f64; 3]) -> Mat3 {
    rotation_from_zyz(&Vec3::new(
        a[0].to_radians(),
        a[1].to_radians(),
        a[2].to_radians(),
    ))
}

/// Chooses `R_vl` for `rig` over the box `b` (m, frame 0): the rotation that minimises the worst
/// `cond(J_X)` over [`SAMPLES_PER_AXIS`]^3 samples while every sample keeps `D >= margin` (m)
/// and a valid `J_X` (see the module docs for the search). `current` is the rig's present
/// `R_vl`; it is kept if nothing feasible does better.
///
/// Errors: [`Error::InvalidField`] (field `workspace`) if `margin` or the box is not positive
/// and finite, if a sample lies less than 0.05 m in front of a real camera (no `R_vl` can fix
/// that), or if no rotation keeps the whole box in front of the virtual camera with the margin.
pub fn tune(rig: &StereoRig, current: &Mat3, b: &WorkspaceBox, margin: f64) -> Result<Tuned> {
    check_box(b)?;
    if !(margin.is_finite() && margin > 0.0) {
        return Err(Error::invalid(
            "margin",
            format!("must be a positive number of metres, got {margin}"),
        ));
    }
    let points = sample_points(b, SAMPLES_PER_AXIS);
    let limits = Limits {
        min_virtual_depth: margin,
        ..Limits::default()
    };
    for p in &points {
        for (name, cam) in [("left", &rig.left), ("right", &rig.right)] {
            let z = cam.depth(p);
            if !(z >= limits.min_depth) {
                return Err(Error::invalid(
                    "workspace",
                    format!(
                        "the point ({:.3}, {:.3}, {:.3}) m of the box is {z:.3} m in front of the \
                         {name} camera (at least {} m needed): no virtual rotation can make the box \
                         valid; move the box",
                        p.x, p.y, p.z, limits.min_depth
                    ),
                ));
            }
        }
    }
    let coarse = sample_points(b, COARSE_SAMPLES_PER_AXIS);
    let obj = Objective {
        rig,
        limits,
        evaluations: std::cell::Cell::new(0),
    };
    // Stage 1: the coarse grid of ZYZ angles on the coarse samples.
    let mut grid: Vec<(f64, Mat3)> = Vec::new();
    for it in 0..=12 {
        let theta = (15.0 * it as f64).to_radians();
        let n_psi = if it == 0 || it == 12 { 1 } else { 12 };
        for ip in 0..n_psi {
            let psi = (30.0 * ip as f64).to_radians();
            for iphi in 0..12 {
                let phi = (30.0 * iphi as f64).to_radians();
                let r = rotation_from_zyz(&Vec3::new(phi, theta, psi));
                grid.push((obj.cost(&r, &coarse), r));
            }
        }
    }
    grid.sort_by(|a, c| a.0.total_cmp(&c.0));
    let mut starts: Vec<Mat3> = vec![*current];
    starts.extend(grid.iter().take(4).map(|(_, r)| *r));
    // Stage 2: Nelder-Mead from each start on a 4x4x4 grid, each end point scored on the full
    // grid; stage 3: Nelder-Mead on the full grid from the best.
    let mid = sample_points(b, MID_SAMPLES_PER_AXIS);
    let full = |r: &Mat3| obj.cost(r, &points);
    let mut best = (*current, full(current));
    let current_cost = best.1;
    for r0 in &starts {
        let f = |w: &Vec3| obj.cost(&(exp(w) * r0), &mid);
        let (w, _) = nelder_mead(&f, Vec3::zeros(), 0.15, 1e-5, 400);
        let r = exp(&w) * r0;
        let c = full(&r);
        if c < best.1 {
            best = (r, c);
        }
    }
    let r0 = best.0;
    let f = |w: &Vec3| full(&(exp(w) * r0));
    let (w, c) = nelder_mead(&f, Vec3::zeros(), 0.05, 1e-6, 400);
    if c < best.1 {
        best = (exp(&w) * r0, c);
    }
    if !(best.1 < INFEASIBLE) {
        return Err(Error::invalid(
            "workspace",
            format!(
                "no virtual rotation keeps every point of the box at least {margin} m in front of \
                 the virtual camera with a valid J_X (box centre ({:.3}, {:.3}, {:.3}) m, \
                 half-widths ({:.3}, {:.3}, {:.3}) m): use a smaller box or classical IBVS",
                b.centre.x, b.centre.y, b.centre.z, b.half.x, b.half.y, b.half.z
            ),
        ));
    }
    // With zero virtual skew, rolling the virtual camera by 180 deg about its optical axis flips
    // the sign of row 3 of J_X and leaves cond(J_X) unchanged: of the two, report the rotation
    // closer to the identity.
    let flipped = rz(std::f64::consts::PI) * best.0;
    let fc = full(&flipped);
    if fc <= best.1 * (1.0 + 1e-9) && angle(&flipped) < angle(&best.0) {
        best = (flipped, fc.max(best.1));
    }
    let kept_current = !(best.1 < current_cost);
    let (r_vl, zyz_deg) = if kept_current {
        (*current, rounded_zyz_deg(current))
    } else {
        let a = rounded_zyz_deg(&best.0);
        let r = rotation_of_zyz_deg(&a);
        if full(&r) < INFEASIBLE {
            (r, a)
        } else {
            // Rounding crossed the margin (a margin-bound optimum): keep the unrounded angles.
            let e = zyz_from_rotation(&best.0);
            let a = [e.x, e.y, e.z].map(f64::to_degrees);
            (rotation_of_zyz_deg(&a), a)
        }
    };
    Ok(Tuned {
        r_vl,
        zyz_deg,
        before: conditioning(rig, current, &points, DEFAULT_COND_ENTER)?,
        after: conditioning(rig, &r_vl, &points, DEFAULT_COND_ENTER)?,
        margin,
        kept_current,
        evaluations: obj.evaluations.get(),
    })
}

/// Checks that a box has a finite centre and positive, finite half-widths.
pub fn check_box(b: &WorkspaceBox) -> Result<()> {
    if !(b.centre.iter().all(|x| x.is_finite()) && b.half.iter().all(|x| x.is_finite() && *x > 0.0))
    {
        return Err(Error::invalid(
            "workspace",
            format!(
                "the box needs a finite centre and positive half-widths, got centre ({}, {}, {}) m, \
                 half-widths ({}, {}, {}) m",
                b.centre.x, b.centre.y, b.centre.z, b.half.x, b.half.y, b.half.z
            ),
        ));
    }
    Ok(())
}

/// The goal's conditioning: `cond(J_X)` at the goal marker's centre and the depth checks of its
/// corners (docs/method.md §2.4, default [`Limits`]), as the controller would see them at the
/// goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalCheck {
    /// The goal marker pose (centre, m, and rotation `R_0o`, frame 0).
    pub pose: Pose,
    /// `Ok(cond(J_X))` at the centre, or why `J_X` is invalid at the goal.
    pub result: std::result::Result<f64, vcc_core::Error>,
}

impl GoalCheck {
    /// Checks the goal marker pose `pose` with `model` (the square marker of docs/method.md §9).
    pub fn new(model: &VccModel, pose: &Pose) -> Self {
        let corners = SquareMarker::default().corners(&pose.t, &pose.r);
        let result = model.jacobian_checked(&pose.t).and_then(|(_, chk)| {
            for c in &corners {
                model.check_depths(c)?;
            }
            Ok(chk.cond)
        });
        Self {
            pose: *pose,
            result,
        }
    }

    /// True if `J_X` is valid at the goal and its condition number is at most `limit`.
    pub fn passes(&self, limit: f64) -> bool {
        self.result.is_ok_and(|c| c <= limit)
    }
}

/// What to servo this rig with, from [`check_rig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Recommendation {
    /// The VCC model as configured: `J_X` valid over the whole box with `cond(J_X)` below the
    /// limit, and the goal (if any) too.
    Vcc,
    /// Tune the virtual camera first: with the tuned `R_vl` the box (and the goal) pass.
    TuneVirtualCamera,
    /// Classical IBVS: no tested virtual rotation makes the box (and the goal) pass.
    Classical,
}

/// The report of `vcc rig check` and `vcc-rt --check`.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// The rig's name.
    pub rig_name: String,
    /// Where the rig came from (`built-in` or a path), for the suggested commands.
    pub rig_source: String,
    /// How the rig's `R_vl` was given.
    pub virtual_camera: VirtualCameraSource,
    /// The rig's `R_vl`.
    pub r_vl: Mat3,
    /// The box checked, m, frame 0.
    pub workspace: WorkspaceBox,
    /// Where the box came from.
    pub workspace_source: WorkspaceSource,
    /// `J_X` over the box with the rig's `R_vl`.
    pub conditioning: BoxConditioning,
    /// The goal's check with the rig's `R_vl`, if a goal was given.
    pub goal: Option<GoalCheck>,
    /// The conditioning limit (vcc-rt's `safety.cond_enter`).
    pub cond_enter: f64,
    /// The tuned alternative (computed only when the rig as configured does not pass), with the
    /// goal's check under it.
    pub tuned: Option<(Tuned, Option<GoalCheck>)>,
    /// The verdict.
    pub recommendation: Recommendation,
}

/// Checks a rig before it servoes: `J_X` over the box `b` (validity, `cond` percentiles), the goal
/// marker pose `goal` if given, against the conditioning limit `cond_enter`. If the rig as
/// configured does not pass and `try_tuning` is set, [`tune`] (with [`DEFAULT_MARGIN`]) tells
/// whether a tuned virtual camera would.
///
/// Errors: those of [`conditioning`] (the model cannot be built) and an invalid box.
#[allow(clippy::too_many_arguments)]
pub fn check_rig(
    doc: &RigDocument,
    rig_source: &str,
    b: &WorkspaceBox,
    workspace_source: WorkspaceSource,
    goal: Option<&Pose>,
    cond_enter: f64,
    try_tuning: bool,
) -> Result<CheckReport> {
    check_box(b)?;
    let setup = &doc.setup;
    let points = sample_points(b, SAMPLES_PER_AXIS);
    let cond = conditioning(&setup.rig, &setup.r_vl, &points, cond_enter)?;
    let model = VccModel::from_setup(setup).map_err(|cause| Error::Rejected {
        field: "virtual_camera".to_owned(),
        message: "the VCC model cannot be built".to_owned(),
        cause,
    })?;
    let goal_check = goal.map(|g| GoalCheck::new(&model, g));
    let passes = |c: &BoxConditioning, g: &Option<GoalCheck>| {
        c.worst() <= cond_enter && g.as_ref().is_none_or(|g| g.passes(cond_enter))
    };
    let mut tuned = None;
    let recommendation = if passes(&cond, &goal_check) {
        Recommendation::Vcc
    } else if try_tuning {
        match tune(&setup.rig, &setup.r_vl, b, DEFAULT_MARGIN) {
            Ok(mut t) => {
                t.before = cond;
                t.after = conditioning(&setup.rig, &t.r_vl, &points, cond_enter)?;
                let tm = VccModel::new(setup.rig, t.r_vl, Limits::default()).ok();
                let tg = goal.and_then(|g| tm.as_ref().map(|m| GoalCheck::new(m, g)));
                let ok = !t.kept_current && passes(&t.after, &tg);
                tuned = Some((t, tg));
                if ok {
                    Recommendation::TuneVirtualCamera
                } else {
                    Recommendation::Classical
                }
            }
            Err(_) => Recommendation::Classical,
        }
    } else {
        Recommendation::Classical
    };
    Ok(CheckReport {
        rig_name: doc.name.clone(),
        rig_source: rig_source.to_owned(),
        virtual_camera: doc.virtual_camera,
        r_vl: setup.r_vl,
        workspace: *b,
        workspace_source,
        conditioning: cond,
        goal: goal_check,
        cond_enter,
        tuned,
        recommendation,
    })
}

/// `(x, y, z)` with `d` decimals.
pub(crate) fn v3(v: &Vec3, d: usize) -> String {
    format!("({:.d$}, {:.d$}, {:.d$})", v.x, v.y, v.z)
}

/// A condition number for reports: 3 significant figures, `inf`, or `-` for NaN.
pub fn cond_text(c: f64) -> String {
    if c.is_nan() {
        "-".to_owned()
    } else if c.is_infinite() {
        "inf".to_owned()
    } else if c >= 100.0 {
        format!("{c:.0}")
    } else if c >= 10.0 {
        format!("{c:.1}")
    } else {
        format!("{c:.2}")
    }
}

/// One line of a conditioning summary: valid fraction, invalid causes, cond p50/p95/max.
pub fn conditioning_line(c: &BoxConditioning) -> String {
    let mut s = format!(
        "J_X valid at {:.1} % of {} samples",
        100.0 * c.valid_fraction(),
        c.samples
    );
    let i = &c.invalid;
    if i.total() > 0 {
        let mut causes = Vec::new();
        for (n, what) in [
            (
                i.beyond_virtual_plane,
                "at or beyond the virtual focal plane (D < 0.02 m)",
            ),
            (i.behind_camera, "behind or too close to a real camera"),
            (i.ill_conditioned, "cond(J_X) > 1e6"),
            (i.other, "non-finite"),
        ] {
            if n > 0 {
                causes.push(format!("{n} {what}"));
            }
        }
        s.push_str(&format!(" ({} invalid: {})", i.total(), causes.join(", ")));
    }
    s.push_str(&format!(
        "; cond(J_X) p50 {}, p95 {}, max {}; valid with cond(J_X) <= {} at {:.1} %; min D {:.3} m",
        cond_text(c.cond_p50),
        cond_text(c.cond_p95),
        cond_text(c.cond_max),
        cond_text(c.limit),
        100.0 * c.within_limit_fraction(),
        c.min_virtual_depth
    ));
    s
}

/// The command that tunes this rig.
fn tune_command(source: &str, name: &str) -> String {
    if source == "built-in" {
        format!("vcc rig tune --rig {name} --out {name}-tuned.toml")
    } else {
        format!("vcc rig tune --rig {source} --write")
    }
}

fn goal_text(g: &GoalCheck, limit: f64) -> String {
    let at = v3(&g.pose.t, 4);
    match g.result {
        Ok(c) if c <= limit => format!("goal at {at} m: cond(J_X) = {}", cond_text(c)),
        Ok(c) => format!(
            "goal at {at} m: cond(J_X) = {} > {} (too ill-conditioned)",
            cond_text(c),
            cond_text(limit)
        ),
        Err(e) => format!("goal at {at} m: J_X invalid: {e}"),
    }
}

impl CheckReport {
    /// True if the goal (if any) is valid with `cond(J_X) <= cond_enter`.
    pub fn goal_passes(&self) -> bool {
        self.goal.as_ref().is_none_or(|g| g.passes(self.cond_enter))
    }

    /// Why the goal is refused (`None` if it passes), naming the cause, the limit
    /// (`limit_name`, e.g. `safety.cond_enter`) and what to do.
    pub fn goal_refusal(&self, limit_name: &str) -> Option<String> {
        let g = self.goal.as_ref()?;
        let cause = match g.result {
            Ok(c) if c <= self.cond_enter => return None,
            Ok(c) => format!(
                "cond(J_X) = {} > {limit_name} = {}",
                cond_text(c),
                cond_text(self.cond_enter)
            ),
            Err(e) => format!("J_X is invalid at the goal ({e})"),
        };
        let remedy = match &self.tuned {
            Some((t, Some(tg))) if tg.passes(self.cond_enter) => format!(
                "run `{}` (tuned R_vl: goal cond(J_X) = {}, worst over the box {}) or set \
                 virtual_camera = \"auto\" in the rig file",
                tune_command(&self.rig_source, &self.rig_name),
                cond_text(tg.result.unwrap_or(f64::NAN)),
                cond_text(t.after.worst())
            ),
            _ => format!(
                "run `{}` or set virtual_camera = \"auto\" in the rig file, or choose another \
                 goal",
                tune_command(&self.rig_source, &self.rig_name)
            ),
        };
        Some(format!(
            "goal at {} m: {cause} on rig `{}`: {remedy}",
            v3(&g.pose.t, 4),
            self.rig_name
        ))
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = zyz_from_rotation(&self.r_vl).map(f64::to_degrees);
        writeln!(
            f,
            "rig `{}` ({}): R_vl ZYZ ({:.3}, {:.3}, {:.3}) deg, {}",
            self.rig_name,
            self.rig_source,
            a.x,
            a.y,
            a.z,
            self.virtual_camera.describe()
        )?;
        writeln!(
            f,
            "workspace (frame 0): centre {} m, half-widths {} m ({}); {n}x{n}x{n} samples",
            v3(&self.workspace.centre, 3),
            v3(&self.workspace.half, 3),
            self.workspace_source.describe(),
            n = SAMPLES_PER_AXIS
        )?;
        writeln!(f, "{}", conditioning_line(&self.conditioning))?;
        if let Some(g) = &self.goal {
            writeln!(f, "{}", goal_text(g, self.cond_enter))?;
        }
        if let Some((t, tg)) = &self.tuned {
            let mut line = format!(
                "tuned R_vl ZYZ ({:.3}, {:.3}, {:.3}) deg: {}",
                t.zyz_deg[0],
                t.zyz_deg[1],
                t.zyz_deg[2],
                conditioning_line(&t.after)
            );
            if let Some(g) = tg {
                line.push_str(&format!("; {}", goal_text(g, self.cond_enter)));
            }
            writeln!(f, "{line}")?;
        }
        let limit = cond_text(self.cond_enter);
        match self.recommendation {
            Recommendation::Vcc => writeln!(
                f,
                "recommendation: VCC (J_X valid over the box with cond(J_X) <= {limit}{})",
                if self.goal.is_some() {
                    ", and at the goal"
                } else {
                    ""
                }
            ),
            Recommendation::TuneVirtualCamera => writeln!(
                f,
                "recommendation: tune the virtual camera: `{}` (or virtual_camera = \"auto\" in the \
                 rig file); then VCC",
                tune_command(&self.rig_source, &self.rig_name)
            ),
            Recommendation::Classical => writeln!(
                f,
                "recommendation: classical IBVS ({})",
                if self.tuned.is_some() {
                    format!(
                        "even the tuned virtual camera leaves the box or the goal invalid or above \
                         cond(J_X) = {limit}"
                    )
                } else {
                    format!(
                        "J_X is invalid or above cond(J_X) = {limit} over the box or at the goal"
                    )
                }
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::resolve_rig_document;
    use vcc_core::rigs::default_virtual_rotation;

    fn parallel() -> RigDocument {
        resolve_rig_document(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/parallel.toml"
        ))
        .unwrap()
    }

    #[test]
    fn samples_cover_the_box_with_its_corners() {
        let b = WorkspaceBox {
            centre: Vec3::new(1.0, 2.0, 3.0),
            half: Vec3::new(0.1, 0.2, 0.3),
        };
        let p = sample_points(&b, 7);
        assert_eq!(p.len(), 343);
        assert!(p.contains(&b.min()) && p.contains(&b.max()));
        assert!(p.iter().any(|q| (q - b.centre).norm() < 1e-12));
        assert_eq!(sample_points(&b, 1), vec![b.centre]);
    }

    #[test]
    fn tuning_the_parallel_rig_lowers_the_worst_cond_tenfold_and_keeps_the_box_valid() {
        let doc = parallel();
        assert_eq!(doc.setup.r_vl, default_virtual_rotation());
        let (b, src) = workspace_of(&doc);
        assert_eq!(src, WorkspaceSource::Declared);
        let t = tune(&doc.setup.rig, &doc.setup.r_vl, &b, DEFAULT_MARGIN).unwrap();
        assert!(!t.kept_current);
        assert!(t.after.all_valid(), "{:?}", t.after);
        assert!(t.after.min_virtual_depth >= DEFAULT_MARGIN - 1e-9);
        // vcc-rt's supervisor (cond_enter = 500) would hold over most of the box before, nowhere
        // after.
        assert!(t.before.within_limit_fraction() < 0.5, "{:?}", t.before);
        assert_eq!(t.after.within_limit, t.after.samples);
        // The default R_vl: the worst cond over the valid part of the box alone is already 10x
        // the tuned worst (and part of the box is invalid).
        assert!(
            t.before.cond_max >= 10.0 * t.after.cond_max,
            "before {:?}\nafter {:?}",
            t.before,
            t.after
        );
        // The reported rotation is the one the angles give, and re-evaluating agrees.
        assert_eq!(t.r_vl, rotation_of_zyz_deg(&t.zyz_deg));
        let again = conditioning(&doc.setup.rig, &t.r_vl, &sample_points(&b, 7), 500.0).unwrap();
        assert_eq!(again, t.after);
        // Deterministic.
        let t2 = tune(&doc.setup.rig, &doc.setup.r_vl, &b, DEFAULT_MARGIN).unwrap();
        assert_eq!(t, t2);
    }

    #[test]
    fn tuning_never_makes_a_rig_worse_and_refuses_a_box_behind_a_camera() {
        for name in ["o", "a", "tripod"] {
            let doc = resolve_rig_document(name).unwrap();
            let (b, src) = workspace_of(&doc);
            assert_eq!(src, WorkspaceSource::Builtin);
            let t = tune(&doc.setup.rig, &doc.setup.r_vl, &b, DEFAULT_MARGIN).unwrap();
            assert!(t.after.all_valid(), "{name}: {:?}", t.after);
            assert!(t.after.worst() <= t.before.worst(), "{name}");
        }
        let doc = parallel();
        let behind = WorkspaceBox {
            centre: Vec3::new(0.0, 0.0, 0.0),
            half: Vec3::repeat(0.1),
        };
        let e = tune(&doc.setup.rig, &doc.setup.r_vl, &behind, DEFAULT_MARGIN).unwrap_err();
        assert!(e.to_string().contains("in front of the left camera"), "{e}");
        let e = tune(&doc.setup.rig, &doc.setup.r_vl, &behind, -1.0).unwrap_err();
        assert!(e.to_string().starts_with("margin"), "{e}");
    }

    #[test]
    fn nelder_mead_finds_a_quadratic_minimum() {
        let f = |x: &Vec3| (x - Vec3::new(1.0, -2.0, 0.5)).norm_squared();
        let (x, v) = nelder_mead(&f, Vec3::zeros(), 0.5, 1e-9, 2000);
        assert!(
            (x - Vec3::new(1.0, -2.0, 0.5)).norm() < 1e-6 && v < 1e-12,
            "{x} {v}"
        );
    }

    #[test]
    fn the_check_recommends_tuning_for_the_parallel_rig_and_vcc_for_rig_o() {
        let doc = parallel();
        let (b, src) = workspace_of(&doc);
        let goal = Pose::new(Mat3::identity(), b.centre).unwrap();
        let r = check_rig(
            &doc,
            "configs/parallel.toml",
            &b,
            src,
            Some(&goal),
            500.0,
            true,
        )
        .unwrap();
        assert_eq!(r.recommendation, Recommendation::TuneVirtualCamera, "{r}");
        assert!(!r.goal_passes());
        let msg = r.goal_refusal("safety.cond_enter").unwrap();
        assert!(msg.contains("> safety.cond_enter = 500"), "{msg}");
        assert!(
            msg.contains("vcc rig tune --rig configs/parallel.toml"),
            "{msg}"
        );
        let text = r.to_string();
        assert!(
            text.contains("recommendation: tune the virtual camera"),
            "{text}"
        );
        let o = resolve_rig_document("o").unwrap();
        let (b, src) = workspace_of(&o);
        let r = check_rig(&o, "built-in", &b, src, None, 500.0, true).unwrap();
        assert_eq!(r.recommendation, Recommendation::Vcc, "{r}");
        assert!(r.tuned.is_none() && r.goal_refusal("x").is_none());
    }
}
