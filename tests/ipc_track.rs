//! `vcc demo --perception aruco --track` (issue 13): the arm follows the moving target marker
//! (ArUco id 1, rendered by `vcc sim-camera --render --target-marker moving`) with the paper's
//! visual offset, the perception process publishing the `Target`; the tracked error, scored from
//! the true corners after settling, stays under a bound.
//!
//! Needs the venv of `ipc_bridge/python/setup_venv.sh` (`.ci/run` creates it).

mod ipc_support;

use std::process::Command;

use ipc_support::{TestDomain, VCC, venv_python};

/// The bound on the RMS of `|X_s - X_sd|` after settling, px. Measured with the test build on
/// the 2-core machine loaded by other builds (load average 17-18): RMS 16.2 px (62 of 486 frames
/// held), 20.4 px and 22.0 px (runs in which vcc-rt held for stale frames in 60-70 % of them).
/// The kinematic law gets no feed-forward of the target's motion, so the error is its lag behind
/// the target (`k_p = 2 /s`, up to ~50 px/s in `X_s`) plus ~0.1 s of image-path latency. The
/// bound, 40 px, leaves 1.8x the worst measured run; an arm following without the offset is off
/// by |(118, 20, -100)| = 156 px, and one left at the start by the path's displacement (47 px
/// 2 s in, before vcc-rt servoed, growing to the path's 0.1 m).
const RMS_BOUND_PX: f64 = 40.0;

fn number_after(text: &str, key: &str) -> Option<f64> {
    let rest = &text[text.find(key)? + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

#[test]
fn the_arm_tracks_the_moving_target_marker_with_the_offset() {
    let python = venv_python();
    let d = TestDomain::new("img-track");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--perception",
            "aruco",
            "--track",
            "--track-settle",
            "5",
            "--track-duration",
            "15",
            "--domain",
            &d.name,
            "--timeout",
            "150",
            "--no-plot",
            "--python",
            &python,
        ])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo --track failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("window complete"), "{text}");
    let rms = number_after(&text, "|e_lin| RMS ").unwrap_or(f64::INFINITY);
    let frames = number_after(&text, "settling, ").unwrap_or(0.0);
    let idle = number_after(&text, "frames not servoing ").unwrap_or(f64::INFINITY);
    // At least a third of the 15 s at 30 Hz scored, and vcc-rt servoing in a fifth of them at
    // least (on the loaded machine it holds whenever two frames are more than 2.5 periods
    // apart: 63 % of the frames in one run).
    assert!(frames >= 150.0, "only {frames} frames scored: {text}");
    assert!(
        idle <= 0.8 * frames,
        "{idle} of {frames} frames not servoing: {text}"
    );
    assert!(
        rms < RMS_BOUND_PX,
        "tracking RMS {rms} px >= {RMS_BOUND_PX}: {text}"
    );
    // The target was followed by the controller (the loop took the perception's targets).
    assert!(text.contains("servoing to the target"), "{text}");
}

/// `--track` needs the rendered images: without `--perception aruco` it is a usage error
/// (exit 2) before any process starts.
#[test]
fn track_without_aruco_perception_is_a_usage_error() {
    let d = TestDomain::new("img-track-usage");
    let out = Command::new(VCC)
        .args(["demo", "--track", "--domain", &d.name, "--no-plot"])
        .output()
        .expect("run vcc demo");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--track: needs --perception aruco"), "{err}");
}
