//! The image path (issue 13): `StereoImages` over zero-copy shared memory, read by Python without
//! copying; images rendered by `vcc sim-camera --render` detected by the ArUco perception process
//! (`ipc_bridge/python/perception.py`) within 0.5 px RMS of the true corners; a marker half
//! outside one image gives no feature sample; the four-process demo converges.
//!
//! Needs the venv of `ipc_bridge/python/setup_venv.sh` (iceoryx2, numpy, opencv-python-headless;
//! `.ci/run` creates it, and each test runs the idempotent script).

mod ipc_support;
mod rt_support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ipc_support::{LONG, TestDomain, VCC, VccProcess};
use rt_support::{DEMO_CONFIG, RtProcess, robot};
use vcc_core::camera::{Camera, Distortion, Intrinsics};
use vcc_core::{Mat3, Vec3};
use vcc_ipc::Topic;
use vcc_ipc::msgs::{ImageHeader, ImagePublisher, PixelFormat, StereoFeatures, StereoImages};
use vcc_sim::render::{MarkerDraw, Renderer};

use ipc_support::{PY_DIR, venv_python};

/// A child killed on drop.
struct Kill(std::process::Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn_python(python: &str, args: &[&str]) -> Kill {
    Kill(
        Command::new(python)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .arg(format!("{PY_DIR}/perception.py"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start perception.py"),
    )
}

fn wait_exit(child: &mut Kill, timeout: Duration) -> (std::process::ExitStatus, String, String) {
    let t0 = Instant::now();
    let status = loop {
        if let Ok(Some(s)) = child.0.try_wait() {
            break s;
        }
        assert!(t0.elapsed() < timeout, "perception.py did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    use std::io::Read;
    let (mut o, mut e) = (String::new(), String::new());
    if let Some(mut s) = child.0.stdout.take() {
        s.read_to_string(&mut o).ok();
    }
    if let Some(mut s) = child.0.stderr.take() {
        s.read_to_string(&mut e).ok();
    }
    (status, o, e)
}

/// The byte pattern of test image `which` (0 left, 1 right) at index `i`.
fn pattern(which: usize, i: usize) -> u8 {
    ((i * 7 + which * 91 + i / 640) % 251) as u8
}

#[test]
fn python_reads_an_image_sample_in_place() {
    let python = venv_python();
    let d = TestDomain::new("img-zc");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-image-publisher").expect("node");
    let topic = Topic::<StereoImages>::open(&node, &domain).expect("service");
    let publisher = ImagePublisher::new(&topic).expect("publisher");
    let mut child = spawn_python(
        &python,
        &["--domain", &d.name, "--probe", "--timeout", "20"],
    );
    let header = ImageHeader {
        t_capture_ns: 1,
        width: 640,
        height: 480,
        format: Some(PixelFormat::Mono8),
        ..ImageHeader::default()
    };
    // No history on the image service: publish until the probe has read one and exited.
    let t0 = Instant::now();
    let mut seq = 0;
    while matches!(child.0.try_wait(), Ok(None)) && t0.elapsed() < LONG {
        seq += 1;
        let h = ImageHeader {
            seq,
            frame_id: seq + 100,
            ..header
        };
        publisher
            .publish_with(&h, |_, img| {
                for (i, b) in img.left.iter_mut().enumerate() {
                    *b = pattern(0, i);
                }
                for (i, b) in img.right.iter_mut().enumerate() {
                    *b = pattern(1, i);
                }
            })
            .expect("publish");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (status, stdout, stderr) = wait_exit(&mut child, LONG);
    assert!(status.success(), "probe failed: {status:?}\n{stderr}");
    let line = stdout.lines().last().expect("probe output");
    let v: serde_json::Value = serde_json::from_str(line).expect("json");
    let u = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {line}"));
    // The numpy arrays' data pointers lie inside the sample iceoryx2 handed out: no copy.
    assert_eq!(u("payload_addr"), u("payload_ptr"), "{line}");
    assert_eq!(
        u("left_data"),
        u("payload_ptr") + u("left_offset"),
        "{line}"
    );
    assert_eq!(
        u("right_data"),
        u("payload_ptr") + u("right_offset"),
        "{line}"
    );
    assert_eq!(u("left_offset"), 56);
    assert_eq!(u("right_offset"), 56 + vcc_ipc::msgs::IMAGE_CAPACITY as u64);
    assert_eq!(v["owndata"], serde_json::Value::Bool(false), "{line}");
    assert_eq!(v["shape"], serde_json::json!([480, 640]));
    // And they show the bytes the Rust side wrote in place.
    let want_l: u64 = (0..640 * 480).map(|i| u64::from(pattern(0, i))).sum();
    let want_r: u64 = (0..640 * 480).map(|i| u64::from(pattern(1, i))).sum();
    assert_eq!(u("left_sum"), want_l, "{line}");
    assert_eq!(u("right_sum"), want_r, "{line}");
    let first: Vec<u64> = (0..8).map(|i| u64::from(pattern(0, i))).collect();
    assert_eq!(v["left_first"], serde_json::json!(first));
    assert_eq!(u("frame_id"), u("seq") + 100);
}

/// `vcc sim-camera --render` (no noise, the demo's start distance) scored by perception.py.
#[test]
fn rendered_corners_are_detected_within_half_a_pixel() {
    let python = venv_python();
    let d = TestDomain::new("img-acc");
    let score = std::env::temp_dir().join(format!("vcc-img-score-{}.json", std::process::id()));
    let mut perception = spawn_python(
        &python,
        &[
            "--domain",
            &d.name,
            "--score",
            score.to_str().unwrap(),
            "--count",
            "20",
            "--timeout",
            "30",
            "--quiet",
        ],
    );
    // Let the subscribers exist first (no history on the image service).
    let stdout = perception.0.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let ready = lines.next().and_then(|l| l.ok()).unwrap_or_default();
    assert!(ready.contains("ready"), "perception said {ready:?}");
    let camera = Kill(
        Command::new(VCC)
            .args([
                "sim-camera",
                "--domain",
                &d.name,
                "--render",
                "--source",
                "scripted",
                "--image-noise",
                "0",
                "--rate",
                "10",
                "--duration",
                "60",
                "--quiet",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start sim-camera"),
    );
    let (status, _, stderr) = wait_exit(&mut perception, Duration::from_secs(90));
    drop(camera);
    assert!(status.success(), "perception failed: {status:?}\n{stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&score).expect("score file")).expect("json");
    let _ = std::fs::remove_file(&score);
    let rms = s["corner_error_rms_px"].as_f64().unwrap_or(f64::INFINITY);
    let frac = s["detected_fraction"].as_f64().unwrap_or(0.0);
    let scored = s["corners_scored"].as_u64().unwrap_or(0);
    assert!(rms < 0.5, "corner RMS {rms} px: {s}");
    assert!(frac >= 0.9, "detected fraction {frac}: {s}");
    assert!(scored >= 8 * 15, "only {scored} corners scored: {s}");
}

/// A rig of two parallel cameras 0.2 m apart, 1 m from the origin, looking along +z.
fn test_rig() -> (Camera, Camera) {
    let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 0.0).unwrap();
    let cam = |x: f64| {
        let c = Vec3::new(x, 0.0, -1.0);
        Camera::new(k, Distortion::NONE, Mat3::identity(), c, 640, 480).unwrap()
    };
    (cam(-0.1), cam(0.1))
}

/// Frames 1..=10 show the marker inside both images, frames 11..=20 with half of it beyond the
/// right border of the left image (still inside the right image): the perception process publishes features for the
/// first ones only, never a sample built from a partial marker.
#[test]
fn a_marker_half_outside_one_image_gives_no_feature_sample() {
    let python = venv_python();
    let d = TestDomain::new("img-half");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-image-publisher").expect("node");
    let topic = Topic::<StereoImages>::open(&node, &domain).expect("service");
    let publisher = ImagePublisher::new(&topic).expect("publisher");
    let feats = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("features")
        .subscriber(None)
        .expect("subscriber");
    let (left, right) = test_rig();
    // The marker is seen from its -z side (as the renderer's texture reads un-mirrored).
    let r = Mat3::identity();
    let inside = Vec3::new(0.0, 0.0, 0.0);
    // Move it right until its centre is at u = 640 in the left image; the right camera (0.2 m
    // to the right) still sees all of it, quiet zone included (0.1 m from the centre).
    let mut outside = inside;
    while left.project(&outside).unwrap().x < 640.0 {
        outside.x += 0.002;
    }
    assert!(
        right
            .project(&(outside + Vec3::new(0.1, 0.0, 0.0)))
            .unwrap()
            .x
            < 630.0
    );
    let mut perception = spawn_python(&python, &["--domain", &d.name, "--quiet", "--count", "20"]);
    let stdout = perception.0.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let ready = lines.next().and_then(|l| l.ok()).unwrap_or_default();
    assert!(ready.contains("ready"), "perception said {ready:?}");
    std::thread::sleep(Duration::from_millis(300));
    let mut rl = Renderer::new(640, 480);
    let mut rr = Renderer::new(640, 480);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let mut got: Vec<u64> = Vec::new();
    for frame in 1..=20u64 {
        let p = if frame <= 10 { inside } else { outside };
        let set = vec![vec![MarkerDraw {
            id: 0,
            half: 0.075,
            p,
            r,
        }]];
        let h = ImageHeader {
            t_capture_ns: vcc_ipc::clock::monotonic_ns(),
            seq: frame,
            frame_id: frame,
            width: 640,
            height: 480,
            format: Some(PixelFormat::Mono8),
            ..ImageHeader::default()
        };
        publisher
            .publish_with(&h, |_, img| {
                rl.render(&left, &set, 1.0, &mut rng, 1, img.left).unwrap();
                rr.render(&right, &set, 1.0, &mut rng, 1, img.right)
                    .unwrap();
            })
            .expect("publish");
        // One frame at a time (the image buffer holds 2): wait until it is processed.
        std::thread::sleep(Duration::from_millis(150));
        while let Some(f) = feats.receive().expect("receive") {
            got.push(f.msg.frame_id);
        }
    }
    let (status, _, stderr) = wait_exit(&mut perception, LONG);
    while let Some(f) = feats.receive().expect("receive") {
        got.push(f.msg.frame_id);
    }
    assert!(status.success(), "perception failed: {status:?}\n{stderr}");
    assert!(
        got.iter().all(|f| *f <= 10),
        "features for a half-visible marker: {got:?}"
    );
    assert!(
        got.len() >= 8,
        "only {} of 10 full frames detected: {got:?}",
        got.len()
    );
}

fn render_camera(d: &TestDomain) -> VccProcess {
    VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--render",
        "--source",
        "robot",
        "--quiet",
    ])
}

/// Four processes: sim-robot, sim-camera --render, perception.py and vcc rt. Killing the
/// perception process (SIGKILL) makes the loop hold (stale features); a new perception process
/// brings it back to servoing.
#[test]
fn perception_killed_holds_and_restarted_servoes() {
    let python = venv_python();
    let d = TestDomain::new("img-kill");
    let _robot = robot(&d);
    let _camera = render_camera(&d);
    let perception = spawn_python(&python, &["--domain", &d.name, "--quiet"]);
    let rtp = RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name]);
    rtp.wait_line(0, Duration::from_secs(60), |l| {
        l.contains("waiting -> servoing")
    })
    .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));
    let mark = rtp.lines().len();
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(perception.0.id() as i32, libc::SIGKILL);
    }
    drop(perception);
    let (idx, _) = rtp
        .wait_line(mark, LONG, |l| {
            l.contains("servoing -> holding (features_stale)")
        })
        .unwrap_or_else(|| panic!("never holding: {:#?}", rtp.lines()));
    let _perception2 = spawn_python(&python, &["--domain", &d.name, "--quiet"]);
    let (_, back) = rtp
        .wait_line(idx + 1, Duration::from_secs(60), |l| {
            l.contains("holding -> servoing")
        })
        .unwrap_or_else(|| panic!("never recovered: {:#?}", rtp.lines()));
    assert!(back.contains("(recovered)"), "{back}");
}

/// `vcc demo --perception aruco` converges (four processes).
#[test]
fn four_process_demo_converges() {
    let python = venv_python();
    let d = TestDomain::new("img-demo");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--perception",
            "aruco",
            "--domain",
            &d.name,
            "--timeout",
            "120",
            "--no-plot",
            "--python",
            &python,
        ])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo --perception aruco failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("converged: yes"), "{text}");
    assert!(text.contains("features: ArUco perception"), "{text}");
    assert!(text.contains("waiting->servoing x1"), "{text}");
}
