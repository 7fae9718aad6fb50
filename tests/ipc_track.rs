//! `vcc demo --perception aruco --track` (issue 13): the arm follows the moving target marker
//! (ArUco id 1, rendered by `vcc sim-camera --render --target-marker moving`) with the paper's
//! visual offset, the perception process publishing the `Target`; the tracked error, scored from
//! the true corners after settling, stays under a bound.
//!
//! Needs the venv of `ipc_bridge/python/setup_venv.sh` (`.ci/run` creates it).

mod ipc_support;

use std::process::Command;

use ipc_support::{TestDomain, VCC, venv_python};

/// The bound on the RMS of `|X_s - X_sd|` after settling, px. Measured (README, ipc_bridge
/// README's images section): RMS RMS_MEASURED px with the test build on the loaded 2-core
/// machine. The kinematic law has no feed-forward of the target's motion, so the error is the
/// lag `|dX_sd/dt| / k_p` plus the image path's latency: with `k_p = 2 /s` and the target's
/// peak speed about 50 px/s in `X_s` it stays near 10-25 px. An arm that does not follow is
/// off by the path's amplitude (0.1 m, about 80 px) and one that follows without the offset by
/// the offset itself (|(118, 20, -100)| = 156 px), so the bound separates those cases.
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
    // At least a third of the 15 s at 30 Hz scored, and servoing in most of them.
    assert!(frames >= 150.0, "only {frames} frames scored: {text}");
    assert!(
        idle <= 0.5 * frames,
        "{idle} of {frames} frames not servoing: {text}"
    );
    assert!(
        rms < RMS_BOUND_PX,
        "tracking RMS {rms} px >= {RMS_BOUND_PX}: {text}"
    );
    // The target was followed by the controller (the loop took the perception's targets).
    assert!(text.contains("servoing to the target"), "{text}");
}
