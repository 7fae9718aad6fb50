//! `[marker]` in the configuration (side length, ArUco id, flange-to-marker transform) reaches
//! the visual chain and both simulators: the true marker pose that `vcc sim-robot` publishes
//! (built-in and MuJoCo plants) is the base, the flange at the published joint angles and the
//! configured transform; the corners `vcc sim-camera` publishes are the configured square at that
//! pose (and far from where the default mount would put them); and the demo converges with it.

mod ipc_support;

use std::time::Duration;

use ipc_support::{TestDomain, VCC, VccProcess, venv_python, wait_for};
use nalgebra::Rotation3;
use vcc_core::marker::SquareMarker;
use vcc_core::{Mat3, Vec2, Vec3, Vec6};
use vcc_ipc::Topic;
use vcc_ipc::msgs::{JointState, MarkerPose, StereoFeatures};

/// The configured marker: 12 cm, id 3, 2 cm / -1 cm / 8 cm off the flange, turned 0.5 rad about
/// the flange's z axis (and facing back along it, as the default).
const SIDE: f64 = 0.12;
const XYZ: [f64; 3] = [0.02, -0.01, 0.08];
const RPY: [f64; 3] = [std::f64::consts::PI, 0.0, 0.5];

fn marker_toml() -> String {
    format!(
        "\n[marker]\nside_m = {SIDE}\naruco_id = 3\nmount_xyz_m = [{}, {}, {}]\n\
         mount_rpy_rad = [{}, {}, {}]\n",
        XYZ[0], XYZ[1], XYZ[2], RPY[0], RPY[1], RPY[2]
    )
}

/// configs/rt-demo.toml with the `[marker]` section, written to a file of its own.
fn config_file(tag: &str) -> (std::path::PathBuf, vcc_rt::setup::Setup) {
    let text = format!("{}{}", vcc_servo::demo::DEMO_CONFIG, marker_toml());
    let path = std::env::temp_dir().join(format!("vcc-marker-{tag}-{}.toml", std::process::id()));
    std::fs::write(&path, &text).expect("write config");
    let cfg = vcc_rt::config::Config::from_toml(&text).expect("config with [marker]");
    let setup = vcc_rt::setup::resolve(&cfg, std::path::Path::new(".")).expect("set-up");
    (path, setup)
}

/// `T_fo` from the numbers above, by nalgebra (URDF rpy: Rz(y) Ry(p) Rx(r)), not vcc-arm.
fn mount() -> (Mat3, Vec3) {
    let r = Rotation3::from_euler_angles(RPY[0], RPY[1], RPY[2]);
    (*r.matrix(), Vec3::from(XYZ))
}

fn drain<M: Copy + vcc_ipc::Message>(sub: &vcc_ipc::Subscriber<M>, keep: &mut Vec<M>) {
    while let Ok(Some(r)) = sub.receive() {
        keep.push(r.msg);
    }
}

fn check_simulators(backend: &str) {
    let (cfg_path, setup) = config_file(backend);
    let cfg = cfg_path.to_str().unwrap();
    assert_eq!(setup.marker.half, SIDE / 2.0);
    assert_eq!(setup.aruco_id, 3);
    let d = TestDomain::new(&format!("mk-{backend}"));
    let python = venv_python();
    let mut robot_args = vec!["sim-robot", "--config", cfg, "--domain", &d.name, "--quiet"];
    if backend == "mujoco" {
        robot_args.extend(["--backend", "mujoco", "--python", &python]);
    }
    let robot = VccProcess::spawn(&robot_args);
    let camera = VccProcess::spawn(&[
        "sim-camera",
        "--config",
        cfg,
        "--domain",
        &d.name,
        "--source",
        "robot",
        "--noise",
        "0",
        "--drop",
        "0",
        "--latency-ms",
        "0",
        "--quiet",
    ]);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-marker").unwrap();
    let js_sub = Topic::<JointState>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let pose_sub = Topic::<MarkerPose>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let feat_sub = Topic::<StereoFeatures>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    // the plant settles in hold for a second
    let mut features = Vec::new();
    wait_for(Duration::from_secs(60), || {
        drain(&feat_sub, &mut features);
        (features.len() > 30).then_some(())
    })
    .unwrap_or_else(|| {
        panic!(
            "no features: robot {:?} camera {:?}",
            robot.errors(),
            camera.errors()
        )
    });
    let (mut states, mut poses) = (Vec::new(), Vec::new());
    std::thread::sleep(Duration::from_millis(50));
    drain(&js_sub, &mut states);
    drain(&pose_sub, &mut poses);
    features.clear();
    wait_for(Duration::from_secs(5), || {
        drain(&feat_sub, &mut features);
        (!features.is_empty()).then_some(())
    })
    .expect("a frame");
    drain(&pose_sub, &mut poses);
    drain(&js_sub, &mut states);

    // the robot's true marker pose: base * flange(q) * T_fo of the same tick
    let (r_fo, p_fo) = mount();
    let mut matched = 0;
    for js in &states {
        let Some(mp) = poses.iter().find(|p| p.seq == js.seq) else {
            continue;
        };
        let f = setup
            .chain
            .chain()
            .flange(&Vec6::from(vcc_ipc::msgs::first6(&js.q)))
            .unwrap();
        let t = setup.base.compose(&f);
        let p = t.t + t.r * p_fo;
        let r = t.r * r_fo;
        let dp = (Vec3::from(mp.position) - p).norm();
        let dr = (0..9)
            .map(|k| (mp.rotation[k / 3][k % 3] - r[(k / 3, k % 3)]).abs())
            .fold(0.0, f64::max);
        assert!(
            dp < 1e-9 && dr < 1e-9,
            "{backend}: marker pose off by {dp:e} m, {dr:e} at seq {}",
            js.seq
        );
        matched += 1;
    }
    assert!(matched > 10, "{backend}: only {matched} state/pose pairs");

    // the camera's corners: the configured square at the latest pose (the arm holds still)
    let mp = poses.last().expect("poses");
    let f = features.last().unwrap();
    let rig = &setup.rig.setup.rig;
    let p = Vec3::from(mp.position);
    let r = Mat3::from_fn(|i, k| mp.rotation[i][k]);
    let sq = SquareMarker { half: SIDE / 2.0 };
    let mut worst = 0.0f64;
    for (i, c) in sq.corners(&p, &r).iter().enumerate() {
        let l = rig.left.project(c).unwrap();
        let rr = rig.right.project(c).unwrap();
        let got_l = Vec2::new(f.left[i][0], f.left[i][1]);
        let got_r = Vec2::new(f.right[i][0], f.right[i][1]);
        worst = worst.max((got_l - l).norm()).max((got_r - rr).norm());
    }
    assert!(
        worst < 0.5,
        "{backend}: corners {worst} px from the configured square"
    );
    // ... and far from the default 0.15 m marker 5 cm straight off the flange
    let default = vcc_core::control::MarkerMount::default();
    let js = states.last().unwrap();
    let t = setup.base.compose(
        &setup
            .chain
            .chain()
            .flange(&Vec6::from(vcc_ipc::msgs::first6(&js.q)))
            .unwrap(),
    );
    let p_def = t.t + t.r * default.r_fo;
    let c_def = SquareMarker::default().corners(&p_def, &(t.r * default.rot_fo));
    let shift = (0..4)
        .map(|i| {
            (rig.left.project(&c_def[i]).unwrap() - Vec2::new(f.left[i][0], f.left[i][1])).norm()
        })
        .fold(0.0, f64::max);
    assert!(
        shift > 20.0,
        "{backend}: the configured mount moved the corners by only {shift} px"
    );
    let _ = std::fs::remove_file(&cfg_path);
}

#[test]
fn the_configured_marker_reaches_the_builtin_plant_and_the_camera() {
    check_simulators("builtin");
}

#[test]
fn the_configured_marker_reaches_the_mujoco_plant_and_the_camera() {
    check_simulators("mujoco");
}

/// The three-process demo converges with the configured marker (kinematic law, built-in plant).
#[test]
fn the_demo_converges_with_a_configured_marker() {
    let (cfg_path, _) = config_file("demo");
    let d = TestDomain::new("mk-demo");
    let out = std::process::Command::new(VCC)
        .args(["demo", "--domain", &d.name, "--timeout", "120", "--no-plot"])
        .arg("--config")
        .arg(&cfg_path)
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo with [marker] failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("converged: yes"), "{text}");
    let _ = std::fs::remove_file(&cfg_path);
}
