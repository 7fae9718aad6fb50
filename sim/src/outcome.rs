//! Outcome classes of a servo run (docs/method.md §9, "Outcome flags"); several may apply at once.

use serde::{Deserialize, Serialize};

/// Convergence tolerance on the centre's position error, m (docs/method.md §9).
pub const CONVERGED_POS: f64 = 1e-3;
/// Convergence tolerance on the orientation error, deg (docs/method.md §9).
pub const CONVERGED_ANG_DEG: f64 = 0.5;
/// Window at the end of a run over which "stuck" is judged, s.
pub const STUCK_WINDOW: f64 = 0.5;
/// Largest `|v|` (m/s) over the window for a run to count as stuck.
pub const STUCK_V: f64 = 1e-4;
/// Largest `|w|` (rad/s) over the window for a run to count as stuck.
pub const STUCK_W: f64 = 1e-3;
/// Condition number above which a run is flagged near-singular.
pub const NEAR_SINGULAR_COND: f64 = 1e3;
/// Smallest admissible corner depth in either real camera, m.
pub const MIN_DEPTH: f64 = 0.05;

/// One time step as the classifier sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Time, s.
    pub t: f64,
    /// Position error of the centre `|p - p_d|`, m.
    pub pos_err: f64,
    /// Orientation error (angle of `R R_d^T`), deg.
    pub ang_err_deg: f64,
    /// `|v|` commanded at this step, m/s.
    pub v_norm: f64,
    /// `|w|` commanded at this step, rad/s.
    pub w_norm: f64,
    /// True if every corner was inside both images `[0, W] x [0, H]` with depth >= 0.05 m.
    pub in_fov: bool,
    /// Smallest virtual depth `D` (true rig) over the corners, m.
    pub min_virtual_depth: f64,
    /// Condition number of the matrix the law inverted (NaN if the step failed).
    pub cond: f64,
    /// True if the pixels were non-finite or a corner was closer than 0.05 m (the run freezes).
    pub diverged: bool,
}

/// The outcome flags of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Outcome {
    /// Both errors stay below 1 mm and 0.5 deg from `convergence_time` until the end.
    pub converged: bool,
    /// The first time after which the run stays converged, s.
    pub convergence_time: Option<f64>,
    /// Not converged, and the commanded twist is (nearly) zero over the last 0.5 s.
    pub stuck: bool,
    /// A corner left an image or came closer than 0.05 m to a camera.
    pub left_fov: bool,
    /// A corner reached `D <= 0` (crossed the virtual focal plane).
    pub crossed_virtual_plane: bool,
    /// The inverted matrix had `cond > 1e3` at some step.
    pub near_singular: bool,
    /// Non-finite pixels or depth below 0.05 m: the run was frozen.
    pub diverged: bool,
    /// The law refused (returned an error, so the zero twist was applied) at some step of the
    /// last 0.5 s while the run was not frozen.
    #[serde(default)]
    pub refused_at_end: bool,
    /// Largest condition number seen.
    pub max_cond: f64,
    /// Final position error, m.
    pub final_pos_err: f64,
    /// Final orientation error, deg.
    pub final_ang_err_deg: f64,
}

impl Outcome {
    /// Classifies a run from its records (in time order; the last record is the final state).
    pub fn classify(records: &[StepRecord]) -> Outcome {
        let mut o = Outcome::default();
        let Some(last) = records.last() else { return o };
        let mut since: Option<f64> = None;
        for r in records {
            if r.pos_err < CONVERGED_POS && r.ang_err_deg < CONVERGED_ANG_DEG {
                since.get_or_insert(r.t);
            } else {
                since = None;
            }
            o.left_fov |= !r.in_fov;
            o.crossed_virtual_plane |= r.min_virtual_depth <= 0.0;
            if r.cond.is_finite() {
                o.max_cond = o.max_cond.max(r.cond);
            }
            o.diverged |= r.diverged;
        }
        o.near_singular = o.max_cond > NEAR_SINGULAR_COND;
        o.converged = since.is_some();
        o.convergence_time = since;
        let t0 = last.t - STUCK_WINDOW;
        let window = records.iter().filter(|r| r.t >= t0);
        let (mv, mw) = window.fold((0.0f64, 0.0f64), |(a, b), r| {
            (a.max(r.v_norm), b.max(r.w_norm))
        });
        o.stuck = !o.converged && mv < STUCK_V && mw < STUCK_W;
        o.refused_at_end = records
            .iter()
            .filter(|r| r.t >= t0)
            .any(|r| !r.diverged && !r.cond.is_finite());
        o.final_pos_err = last.pos_err;
        o.final_ang_err_deg = last.ang_err_deg;
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(t: f64, pos: f64, ang: f64, v: f64) -> StepRecord {
        StepRecord {
            t,
            pos_err: pos,
            ang_err_deg: ang,
            v_norm: v,
            w_norm: v,
            in_fov: true,
            min_virtual_depth: 0.5,
            cond: 10.0,
            diverged: false,
        }
    }

    fn traj(f: impl Fn(f64) -> StepRecord) -> Vec<StepRecord> {
        (0..=400).map(|k| f(f64::from(k) * 0.01)).collect()
    }

    #[test]
    fn converged_run() {
        let o = Outcome::classify(&traj(|t| {
            rec(t, 0.5 * (-5.0 * t).exp(), 30.0 * (-5.0 * t).exp(), 0.1)
        }));
        assert!(o.converged && !o.stuck && !o.left_fov && !o.diverged && !o.near_singular);
        // 0.5 e^{-5t} < 1e-3 from t = 1.243, 30 e^{-5t} < 0.5 from t = 0.819
        let t = o.convergence_time.unwrap();
        assert!((t - 1.25).abs() < 0.011, "{t}");
    }

    #[test]
    fn converged_then_left_is_not_converged() {
        let o = Outcome::classify(&traj(|t| {
            rec(t, if t > 3.0 { 0.01 } else { 1e-4 }, 0.0, 0.1)
        }));
        assert!(!o.converged);
    }

    #[test]
    fn stuck_run() {
        let o = Outcome::classify(&traj(|t| {
            rec(t, 0.05, 10.0, if t < 2.0 { 0.1 } else { 1e-6 })
        }));
        assert!(o.stuck && !o.converged);
        // still moving: not stuck
        let o = Outcome::classify(&traj(|t| rec(t, 0.05, 10.0, 0.1)));
        assert!(!o.stuck);
    }

    #[test]
    fn fov_plane_singular_and_diverged_flags() {
        let o = Outcome::classify(&traj(|t| StepRecord {
            in_fov: t < 1.0,
            ..rec(t, 0.1, 1.0, 0.1)
        }));
        assert!(o.left_fov && !o.crossed_virtual_plane);
        let o = Outcome::classify(&traj(|t| StepRecord {
            min_virtual_depth: 0.3 - t * 0.1,
            ..rec(t, 0.1, 1.0, 0.1)
        }));
        assert!(o.crossed_virtual_plane);
        let o = Outcome::classify(&traj(|t| StepRecord {
            cond: 10.0 + 1e3 * t,
            ..rec(t, 0.1, 1.0, 0.1)
        }));
        assert!(o.near_singular && o.max_cond > 4000.0);
        let o = Outcome::classify(&traj(|t| StepRecord {
            diverged: t > 2.0,
            ..rec(t, 0.1, 1.0, 0.0)
        }));
        assert!(o.diverged && o.stuck);
    }
}
