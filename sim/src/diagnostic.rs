//! The orientation-stability diagnostic of docs/method.md §4.2 at a goal pose: for each way of building
//! the visual frame, the visual axis angle, `cond(J_X)` and the eigenvalues of `G J_w^-1`, where
//! `G = de/dw_0` is the linearised map from the object's angular velocity to the log-map error.
//! The goal attracts `w = -lambda J_w^-1 e` only if every eigenvalue has a positive real part.

use crate::scenario::ObjectPose;
use serde::Serialize;
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::orientation::{
    FrameKind, orientation_gain_matrix, stability_eigenvalues, visual_axis_angle, visual_frame,
};
use vcc_core::rigs::RigSetup;
use vcc_core::vcc::VccModel;

/// The diagnostic of one frame construction at one pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameDiagnostic {
    /// The frame construction (`gs`, `polar`, `undist`, `tri`).
    pub frame: &'static str,
    /// Angle between the visual x and y axes in composite-feature space, deg (90 = conformal).
    pub axis_angle_deg: f64,
    /// `cond(J_X)` at the centre.
    pub cond_jx: f64,
    /// Eigenvalues `(re, im)` of `G J_w^-1` with `J_w = I`.
    pub eigenvalues: [(f64, f64); 3],
    /// True if every eigenvalue has a positive real part (locally attractive goal).
    pub stable: bool,
}

/// The frames the diagnostic covers, with their report names.
pub const FRAMES: [(FrameKind, &str); 4] = [
    (FrameKind::Gs, "gs"),
    (FrameKind::Polar, "polar"),
    (FrameKind::Undist, "undist"),
    (FrameKind::Tri, "tri"),
];

/// The diagnostic of every frame construction at `goal` (seen through the set-up's own rig,
/// `ysign = -1`, `J_w = I`).
pub fn goal_diagnostics(
    setup: &RigSetup,
    goal: &ObjectPose,
) -> crate::Result<Vec<FrameDiagnostic>> {
    let model = VccModel::from_setup(setup)?;
    let marker = SquareMarker::default();
    let obs = StereoObservation::project(&setup.rig, &marker, &goal.p, &goal.r)?;
    let f = model.marker_features(&obs)?;
    let (_, chk) = model.jacobian_checked(&goal.p)?;
    let axis = visual_axis_angle(&f).to_degrees();
    FRAMES
        .iter()
        .map(|&(kind, name)| {
            let r_sd = visual_frame(&model, &f, kind, -1.0)?;
            let g = orientation_gain_matrix(&model, &marker, &goal.p, &goal.r, kind, -1.0, &r_sd)?;
            let eigenvalues = stability_eigenvalues(&g)?;
            Ok(FrameDiagnostic {
                frame: name,
                axis_angle_deg: axis,
                cond_jx: chk.cond,
                eigenvalues,
                stable: eigenvalues.iter().all(|e| e.0 > 0.0),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::paper_poses;
    use vcc_core::rigs::{rig_a, rig_o, rig_tripod};

    fn by_name<'a>(d: &'a [FrameDiagnostic], n: &str) -> &'a FrameDiagnostic {
        d.iter().find(|x| x.frame == n).unwrap()
    }

    #[test]
    fn metric_frame_has_g_equal_identity_everywhere() {
        for s in [rig_o().unwrap(), rig_a().unwrap(), rig_tripod().unwrap()] {
            let (_, goal) = paper_poses(&s);
            let d = goal_diagnostics(&s, &goal).unwrap();
            let tri = by_name(&d, "tri");
            assert!(tri.stable);
            for e in tri.eigenvalues {
                assert!((e.0 - 1.0).abs() < 1e-5 && e.1.abs() < 1e-5, "{e:?}");
            }
        }
    }

    #[test]
    fn visual_space_frame_is_unstable_at_the_tripod_paper_goal() {
        // Measured: the tripod's composite features are strongly anisotropic, and the Gram-Schmidt
        // frame built in visual space repels the loop at this goal (vcc_log fails there).
        let s = rig_tripod().unwrap();
        let (_, goal) = paper_poses(&s);
        let d = goal_diagnostics(&s, &goal).unwrap();
        assert!(!by_name(&d, "gs").stable, "{:?}", by_name(&d, "gs"));
        assert!(by_name(&d, "undist").stable);
        let a = rig_a().unwrap();
        let (_, goal) = paper_poses(&a);
        let d = goal_diagnostics(&a, &goal).unwrap();
        assert!(!by_name(&d, "gs").stable && !by_name(&d, "polar").stable);
        assert!(by_name(&d, "undist").stable);
        let o = rig_o().unwrap();
        let (_, goal) = paper_poses(&o);
        assert!(by_name(&goal_diagnostics(&o, &goal).unwrap(), "gs").stable);
    }
}
