//! `vcc scenario ur5-regulate` and `vcc scenario ur5-track` end to end (short runs): the summary,
//! the adaptation comparison, the CSV and the PNG.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let p = std::env::temp_dir().join(format!("vcc-cli-ur5-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p).expect("create the temp dir");
    p
}

fn vcc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_vcc"))
        .args(args)
        .output()
        .expect("the vcc binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn ur5_track_writes_summary_csv_and_plot() {
    let dir = temp_dir("track");
    let csv = dir.join("track.csv");
    let png = dir.join("track.png");
    let (ok, out, err) = vcc(&[
        "scenario",
        "ur5-track",
        "--controller",
        "smc",
        "--duration",
        "0.5",
        "--adaptation",
        "both",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for needle in [
        "ur5-track on rig `o`: controller smc, adaptation on",
        "visual offset on X_s(o): (118, 20, -100) px",
        "visual position (px)",
        "adaptation on vs off",
        "RMS position (px)",
        "saturation:",
    ] {
        assert!(out.contains(needle), "missing `{needle}` in:\n{out}");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t_s,q1_rad"));
    assert_eq!(lines.count(), 501);
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
    assert!(bytes.len() < 250_000, "{} bytes", bytes.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ur5_regulate_kinematic_and_bad_arguments() {
    let (ok, out, err) = vcc(&[
        "scenario",
        "ur5-regulate",
        "--controller",
        "kinematic",
        "--duration",
        "0.3",
        "--noise",
        "0",
        "--drop",
        "0",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("ur5-regulate on rig `o`: controller kinematic"),
        "{out}"
    );
    let (ok, _, err) = vcc(&["scenario", "ur5-track", "--controller", "pid"]);
    assert!(!ok);
    assert!(err.contains("pid"), "{err}");
    let (ok, _, err) = vcc(&["scenario", "ur5-track", "--offset", "1,2"]);
    assert!(!ok);
    assert!(err.contains("three"), "{err}");
}
