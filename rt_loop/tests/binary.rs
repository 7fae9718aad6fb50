//! The `vcc-rt` binary itself (the production process, linked without any simulator): its
//! argument and configuration checks and exit codes. The multi-process tests with the simulators
//! are in the root package's `tests/rt_processes.rs` (they run the same code as `vcc rt`).

use std::process::Command;

const VCC_RT: &str = env!("CARGO_BIN_EXE_vcc-rt");
const DEMO_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/rt-demo.toml");

#[test]
fn bad_config_exits_64_and_names_the_field() {
    let dir = std::env::temp_dir().join(format!("vcc-rt-badcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        (
            "[loop]\nrate_hz = 250\n",
            "loop.rate_hz: must be one of 125, 500, 1000, got 250",
        ),
        (
            "[safety]\nrecovery_frames = 0\n",
            "safety.recovery_frames: must be in 1..=100",
        ),
        (
            "[limits]\ntorque = [1.0, 1.0, 1.0, 1.0, 1.0]\n",
            "limits.torque",
        ),
        ("[loop]\nrate = 1000\n", "unknown field `rate`"),
        ("rig = \"no-such-rig\"\n", "rig"),
        (
            "[safety]\nepipolar_px = -1.0\n",
            "safety.epipolar_px: must be in (0, 100], got -1.0",
        ),
        (
            "[limits]\nposition_max = [7.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
            "limits.position_max[0]: must be in [-6.283185307179586, 6.283185307179586], got 7.0",
        ),
        // one entry per joint: 7 for the built-in 6-joint UR5, 6 for the 7-joint Panda
        (
            "[limits]\nvelocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]\n",
            "limits.velocity: 7 entries, but the arm (robot.model) has 6 joints",
        ),
        (
            concat!(
                "[robot]\nmodel = \"",
                env!("CARGO_MANIFEST_DIR"),
                "/../robots/panda.urdf\"\n[limits]\ntorque = [80.0, 80.0, 80.0, 80.0, 10.0, 10.0]\n"
            ),
            "limits.torque: 6 entries, but the arm (robot.model) has 7 joints",
        ),
        // and a 7th entry looser than the Panda's 2.61 rad/s
        (
            concat!(
                "[robot]\nmodel = \"",
                env!("CARGO_MANIFEST_DIR"),
                "/../robots/panda.urdf\"\n[limits]\nvelocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0]\n"
            ),
            "limits.velocity[6]: must be in (0, 2.61], got 3.0",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = dir.join(format!("bad{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let out = Command::new(VCC_RT)
            .arg("--config")
            .arg(&p)
            .arg("--check")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(64), "{text}: {err}");
        assert!(err.contains(want), "{text}: {err}");
    }
    let out = Command::new(VCC_RT)
        .args(["--config", "/nonexistent/x.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(64));
    let out = Command::new(VCC_RT)
        .args(["--config", DEMO_CONFIG, "--check"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("configuration OK"), "{text}");
    assert!(
        text.contains("safety.epipolar_px 3 px") && text.contains("[6.2832,6.2832"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The production process links no simulator, no plotting and no thread pool: `cargo tree` of
/// the `vcc-rt` package (normal dependencies) names none of them.
#[test]
fn vcc_rt_depends_on_no_simulator_and_no_plotting() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args([
            "tree",
            "-p",
            "vcc-rt",
            "-e",
            "normal",
            "--prefix",
            "none",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo tree");
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(tree.contains("vcc-rig"), "{tree}");
    assert!(tree.contains("iceoryx2"), "{tree}");
    for forbidden in ["vcc-sim ", "plotters", "rayon", "vcc-servo "] {
        assert!(
            !tree.lines().any(|l| l.starts_with(forbidden)),
            "vcc-rt depends on {forbidden}:\n{tree}"
        );
    }
}

/// The goal check (docs/method.md §2.4): on the parallel rig of configs/parallel.toml with the
/// default virtual rotation `J_X` is ill-conditioned at the goal, so `--check` exits 64 naming
/// `cond(J_X)`, `safety.cond_enter` and the remedy; the same rig with `virtual_camera = "auto"`
/// (tuned at load) passes.
#[test]
fn an_ill_conditioned_goal_exits_64_and_an_auto_tuned_rig_passes() {
    let dir = std::env::temp_dir().join(format!("vcc-rt-goalcond-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let parallel = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/parallel.toml");
    let text = std::fs::read_to_string(parallel).unwrap();
    let auto_rig = dir.join("parallel-auto.toml");
    let auto_text = text.replacen(
        "name = \"parallel\"\n",
        "name = \"parallel\"\nvirtual_camera = \"auto\"\n",
        1,
    );
    assert_ne!(auto_text, text);
    std::fs::write(&auto_rig, auto_text).unwrap();
    let run = |rig: &str, extra: &str| {
        let p = dir.join("cfg.toml");
        std::fs::write(&p, format!("rig = \"{rig}\"\n{extra}")).unwrap();
        Command::new(VCC_RT)
            .arg("--config")
            .arg(&p)
            .arg("--check")
            .output()
            .unwrap()
    };
    let far = far_base(parallel);
    let out = run(parallel, &far);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(64), "{err}");
    assert!(err.contains("configuration error: goal at"), "{err}");
    assert!(err.contains("cond(J_X) = "), "{err}");
    assert!(
        err.contains("> safety.cond_enter = 500 on rig `parallel`"),
        "{err}"
    );
    assert!(err.contains("vcc rig tune --rig"), "{err}");
    // A higher limit lets the same goal through: the refusal is the limit's, not the rig's.
    let out = run(
        parallel,
        &format!("{far}[safety]\ncond_enter = 5000.0\ncond_exit = 3000.0\n"),
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(auto_rig.to_str().unwrap(), "");
    let so = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(so.contains("tuned at load"), "{so}");
    assert!(so.contains("recommendation: VCC"), "{so}");
    assert!(so.contains("configuration OK"), "{so}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A `[robot]` table with an explicit base that puts the marker, at the start configuration,
/// 1.5 m in front of the parallel rig's left camera facing the cameras (where its default virtual
/// camera is ill-conditioned at the configured goal; the automatic placement would avoid it).
fn far_base(rig: &str) -> String {
    use vcc_core::control::MarkerMount;
    use vcc_core::robot::placement::{facing_pose, placement};
    let setup = vcc_rig::resolve_rig(rig).expect("rig");
    let start = facing_pose(&setup, &vcc_core::Vec3::new(0.0, 0.0, 1.5)).expect("facing");
    let base = placement(&start, &MarkerMount::default()).expect("placement");
    let rv = vcc_core::so3::log(&base.r)
        .expect("log")
        .map(f64::to_degrees);
    format!(
        "[robot]\nbase = \"explicit\"\nbase_position = [{:?}, {:?}, {:?}]\nbase_rotvec_deg = [{:?}, {:?}, {:?}]\n",
        base.t.x, base.t.y, base.t.z, rv.x, rv.y, rv.z
    )
}
