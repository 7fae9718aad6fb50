//! The MuJoCo plant (`vcc sim-robot --backend mujoco`, ipc_bridge/python/mujoco_plant.py):
//!
//! * MuJoCo's mass matrix, gravity torques and tip pose of the shipped URDFs agree with the
//!   project's model of the same files (vcc-arm + vcc-core) at several joint angles: the URDF
//!   was loaded as intended (frames, inertials, armature);
//! * the plant takes commands like the built-in one: the lease holder's torque commands are
//!   applied and echoed (`last_command_seq`, `mode`, `lease_session`), a restarted seq counter is
//!   accepted at its second lower value, another session's commands are refused, and it falls back
//!   to hold when the commands stop; its seq check decides as the Rust `Validator` on the same
//!   streams;
//! * DH tables reach MuJoCo as URDF (vcc_arm::export) with the same dynamics;
//! * the adaptive SMC tracks the moving target marker on it (image path);
//! * the adaptive sliding-mode controller converges on it in the three-process demo.
//!
//! Needs the venv of ipc_bridge/python/setup_venv.sh (created on first use, as the other Python
//! tests do).

mod ipc_support;

use std::process::Command;
use std::time::Duration;

use ipc_support::{PY_DIR, TestDomain, VCC, VccProcess, venv_python, wait_for};
use vcc_core::robot::{JointMat, JointVec};
use vcc_ipc::Topic;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, MAX_JOINTS};

const ROBOTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots");

/// Joint angles spread over the workspace, rad.
const QS: [[f64; 6]; 4] = [
    [0.0, -1.5, 1.55, -0.05, std::f64::consts::FRAC_PI_2, 0.0],
    [0.1, -1.2, 1.5, -0.4, 1.6, 0.3],
    [-2.0, 0.7, -2.2, 1.9, -0.6, 2.5],
    [1.3, -2.6, 0.4, 3.0, 2.2, -1.1],
];

/// Relative agreement demanded of MuJoCo and the project's model: both are exact rigid-body
/// algorithms in double precision (CRBA/RNEA), so only rounding may differ.
const REL_TOL: f64 = 1e-9;

fn compare_dynamics(file: &str) {
    let path = format!("{ROBOTS}/{file}");
    let arm = vcc_arm::ArmModel::load(std::path::Path::new(&path), None).expect("load URDF");
    compare_model_dynamics(file, &arm, &path, &QS);
}

/// The Franka Panda's joint angles for the comparisons, rad (inside its ranges).
const QS7: [[f64; 7]; 4] = [
    [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
    [0.3, 0.4, -0.5, -1.2, 0.7, 2.0, -1.1],
    [-1.9, 1.2, 2.1, -0.4, -2.5, 0.3, 2.6],
    [2.5, -1.5, -2.7, -2.9, 1.4, 3.5, 0.1],
];

/// A DH table as `vcc sim-robot --backend mujoco` gives it to MuJoCo: its serial form written as
/// URDF (vcc_arm::export) into a file of the test's own; compared with the project's model of the
/// table (`ArmModel::from_dh_str`: for a standard all-revolute table the core's DH path, not the
/// serial form the URDF is written from).
fn compare_dh_dynamics<const N: usize>(label: &str, text: &str, qs: &[[f64; N]]) {
    let arm = vcc_arm::ArmModelN::<N>::from_dh_str(text).expect("load DH table");
    let serial = vcc_arm::dh::DhTable::from_toml(text)
        .and_then(|t| t.to_serial())
        .expect("serial form");
    // one directory per table: the tests run in parallel threads of one process
    let dir = std::env::temp_dir().join(format!("vcc-mj-dh-{}-{label}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{label}.urdf"));
    std::fs::write(&path, vcc_arm::export::to_urdf(&arm.name, &serial)).unwrap();
    compare_model_dynamics(label, &arm, &path.display().to_string(), qs);
    let _ = std::fs::remove_dir_all(&dir);
}

/// MuJoCo's `--print-dynamics` of the `N`-joint arm at `qs` (`--joints=N` unless 6) against the
/// project's model `arm`.
fn compare_model_dynamics<const N: usize>(
    file: &str,
    arm: &vcc_arm::ArmModelN<N>,
    path: &str,
    qs: &[[f64; N]],
) {
    let python = venv_python();
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut cmd = Command::new(&python);
    cmd.arg(format!("{PY_DIR}/mujoco_plant.py"))
        .arg(format!("--urdf={path}"))
        .arg(format!("--tip={}", arm.tip_link))
        .arg(format!("--armature={}", list(arm.armature.as_slice())))
        .arg(format!(
            "--gravity={}",
            list((arm.chain.base().r.transpose() * arm.chain.gravity_vector()).as_slice())
        ))
        .arg("--print-dynamics");
    if N != 6 {
        cmd.arg(format!("--joints={N}"));
    }
    for q in qs {
        cmd.arg(format!("--q={}", list(q)));
    }
    let out = cmd.output().expect("run mujoco_plant.py");
    assert!(
        out.status.success(),
        "mujoco_plant.py --print-dynamics failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rows = rows.as_array().expect("a list");
    assert_eq!(rows.len(), qs.len());
    let num = |v: &serde_json::Value| v.as_f64().expect("a number");
    for (q, row) in qs.iter().zip(rows) {
        let q = JointVec::<N>::from(*q);
        let m_ref =
            arm.chain.mass_matrix(&q).unwrap() + JointMat::<N>::from_diagonal(&arm.armature);
        let g_ref = arm.chain.gravity(&q).unwrap();
        let f_ref = arm.chain.flange(&q).unwrap();
        let m = JointMat::<N>::from_fn(|i, k| num(&row["mass_matrix"][i][k]));
        let g = JointVec::<N>::from_fn(|i, _| num(&row["gravity"][i]));
        let dm = (m - m_ref).abs().max() / m_ref.abs().max();
        let dg = (g - g_ref).abs().max() / g_ref.abs().max().max(1.0);
        let dp = (0..3)
            .map(|i| (num(&row["tip_position"][i]) - f_ref.t[i]).abs())
            .fold(0.0, f64::max);
        let dr = (0..9)
            .map(|k| (num(&row["tip_rotation"][k / 3][k % 3]) - f_ref.r[(k / 3, k % 3)]).abs())
            .fold(0.0, f64::max);
        eprintln!("{file} q={q:?}: |dM|/|M| {dm:.2e}, |dg|/|g| {dg:.2e}, tip {dp:.2e} m {dr:.2e}");
        assert!(
            dm < REL_TOL,
            "{file} at {q:?}: mass matrix differs by {dm:e} (relative)\nMuJoCo {m}\nmodel {m_ref}"
        );
        assert!(
            dg < REL_TOL,
            "{file} at {q:?}: gravity differs by {dg:e}\nMuJoCo {g}\nmodel {g_ref}"
        );
        assert!(
            dp < 1e-12 && dr < 1e-12,
            "{file} at {q:?}: tip pose differs ({dp:e} m, {dr:e})"
        );
    }
}

#[test]
fn mujoco_dynamics_of_the_ur5_urdf_match_the_model() {
    compare_dynamics("ur5.urdf");
}

#[test]
fn mujoco_dynamics_of_the_ur10e_urdf_match_the_model() {
    compare_dynamics("ur10e.urdf");
}

#[test]
fn mujoco_dynamics_of_the_ur5_dh_table_match_the_model() {
    compare_dh_dynamics(
        "ur5_dh",
        &std::fs::read_to_string(format!("{ROBOTS}/ur5_dh.toml")).unwrap(),
        &QS,
    );
}

/// The 7-joint Franka Panda on MuJoCo (`--joints=7`): its URDF and its modified-DH table
/// (robots/panda-dh.toml, through the URDF export) have MuJoCo's dynamics of the project's model.
#[test]
fn mujoco_dynamics_of_the_panda_urdf_and_dh_table_match_the_model() {
    let path = format!("{ROBOTS}/panda.urdf");
    let arm = vcc_arm::ArmModelN::<7>::load(std::path::Path::new(&path), None).unwrap();
    compare_model_dynamics("panda.urdf", &arm, &path, &QS7);
    compare_dh_dynamics(
        "panda_dh",
        &std::fs::read_to_string(format!("{ROBOTS}/panda-dh.toml")).unwrap(),
        &QS7,
    );
}

/// A modified (Craig) table with a prismatic joint, joint offsets and full inertia tensors.
const MODIFIED_DH: &str = r#"
name = "modified-test"
convention = "modified"

[[joint]]
d = 0.3
a = 0.0
alpha = 0.0
theta = 0.2
lower = -3.0
upper = 3.0
velocity = 2.0
effort = 150.0
mass = 4.0
com = [0.01, -0.03, 0.1]
inertia = [0.02, 0.001, -0.002, 0.03, 0.003, 0.015]

[[joint]]
d = 0.05
a = 0.1
alpha = 1.5707963267948966
theta = -0.4
lower = -3.0
upper = 3.0
velocity = 2.0
effort = 150.0
mass = 6.0
com = [0.2, 0.01, -0.02]
inertia = [0.03, -0.002, 0.001, 0.12, 0.0, 0.11]

[[joint]]
kind = "prismatic"
d = 0.1
a = 0.4
alpha = -1.5707963267948966
theta = 0.3
lower = -0.2
upper = 0.8
velocity = 0.5
effort = 400.0
mass = 2.5
com = [0.0, 0.02, 0.15]
inertia = [0.03, 0.0, 0.001, 0.03, -0.001, 0.004]

[[joint]]
d = 0.12
a = 0.0
alpha = 1.5707963267948966
lower = -3.0
upper = 3.0
velocity = 3.0
effort = 28.0
mass = 1.2
com = [0.0, -0.01, 0.02]
inertia = [0.002, 0.0001, 0.0, 0.002, 0.0, 0.0012]

[[joint]]
d = 0.09
a = 0.02
alpha = -1.5707963267948966
theta = 1.0
lower = -3.0
upper = 3.0
velocity = 3.0
effort = 28.0
mass = 1.1
com = [0.01, 0.0, 0.015]
inertia = [0.0021, 0.0, 0.0002, 0.0019, 0.0, 0.0011]

[[joint]]
d = 0.08
a = 0.0
alpha = 1.5707963267948966
lower = -3.0
upper = 3.0
velocity = 3.0
effort = 28.0
mass = 0.3
com = [0.0, 0.0, -0.01]
inertia = [0.0001, 0.0, 0.0, 0.0001, 0.0, 0.00015]
"#;

#[test]
fn mujoco_dynamics_of_a_modified_dh_table_with_a_prismatic_joint_match_the_model() {
    compare_dh_dynamics("modified_dh", MODIFIED_DH, &QS);
}

fn latest_state(sub: &vcc_ipc::Subscriber<JointState>) -> Option<JointState> {
    let mut last = None;
    while let Ok(Some(r)) = sub.receive() {
        last = Some(r.msg);
    }
    last
}

/// Torque commands of the lease holder are applied and echoed; another session is refused; when
/// the commands stop the plant falls back to hold (mode 0) and keeps the arm where it is.
#[test]
fn the_mujoco_plant_takes_commands_like_the_built_in_one() {
    let python = venv_python();
    let d = TestDomain::new("mj-cmd");
    let plant = VccProcess::spawn(&[
        "sim-robot",
        "--backend",
        "mujoco",
        "--python",
        &python,
        "--domain",
        &d.name,
        "--duration",
        "30",
    ]);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-mj-controller").unwrap();
    let state_sub = Topic::<JointState>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let cmd_pub = Topic::<JointCommand>::open(&node, &domain)
        .unwrap()
        .publisher()
        .unwrap();
    let first = wait_for(Duration::from_secs(60), || latest_state(&state_sub))
        .unwrap_or_else(|| panic!("no JointState from the MuJoCo plant: {:?}", plant.errors()));
    assert_eq!(first.mode, CommandMode::Hold as u32);
    assert_eq!(first.lease_session, 0);
    let q0 = first.q;

    // 0.3 s of +5 N m on the last joint (session A) at 500 Hz.
    let session_a = 0x1234_5678_9abc_def1;
    let mut seq = 0;
    let t0 = std::time::Instant::now();
    let mut applied = None;
    while t0.elapsed() < Duration::from_millis(300) {
        seq += 1;
        let mut values = [0.0; 6];
        values[5] = 5.0;
        cmd_pub
            .publish(&JointCommand {
                t_ns: monotonic_ns(),
                seq,
                session: session_a,
                mode: CommandMode::Torque as u32,
                joints: 6,
                values: vcc_ipc::msgs::joint_array(&values),
                ..JointCommand::default()
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
        if let Some(s) = latest_state(&state_sub) {
            applied = Some(s);
        }
    }
    let s = applied.expect("states while commanding");
    assert_eq!(s.mode, CommandMode::Torque as u32, "{s:?}");
    assert_eq!(s.lease_session, session_a);
    assert!(
        s.last_command_seq > seq / 2 && s.last_command_seq <= seq,
        "{s:?}"
    );
    assert_eq!(s.tau[5], 5.0);
    // the free wrist turned under the torque (the others are held only by gravity and friction)
    assert!(
        s.q[5] - q0[5] > 0.01,
        "wrist 3 did not turn: {} -> {}",
        q0[5],
        s.q[5]
    );

    // A's controller restarts its counter on the same publisher: the first lower seq is
    // rejected, the second (higher than the first) accepted as a restart (validate.rs's rule)
    let restart = |seq: u64| {
        let mut values = [0.0; MAX_JOINTS];
        values[5] = 5.0;
        cmd_pub
            .publish(&JointCommand {
                t_ns: monotonic_ns(),
                seq,
                session: session_a,
                mode: CommandMode::Torque as u32,
                joints: 6,
                values,
                ..JointCommand::default()
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(15));
        latest_state(&state_sub).expect("state").last_command_seq
    };
    assert_eq!(restart(1), seq, "the first lower seq was applied");
    assert_eq!(restart(2), 2, "the restarted counter was not accepted");
    let seq = 2;

    // another session while A is active: refused (A keeps the lease)
    cmd_pub
        .publish(&JointCommand {
            t_ns: monotonic_ns(),
            seq: seq + 1,
            session: 0x0fed_cba9_8765_4321,
            mode: CommandMode::Torque as u32,
            joints: 6,
            ..JointCommand::default()
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let s = latest_state(&state_sub).expect("state");
    assert_eq!(s.lease_session, session_a);
    assert_eq!(
        s.last_command_seq, seq,
        "the other session's command was applied"
    );

    // commands stop: hold after the 50 ms command timeout, the lease free after 200 ms
    std::thread::sleep(Duration::from_millis(400));
    let s = latest_state(&state_sub).expect("state");
    assert_eq!(s.mode, CommandMode::Hold as u32, "{s:?}");
    assert_eq!(s.lease_session, 0);
    let q_hold = s.q[5];
    std::thread::sleep(Duration::from_millis(500));
    let s = latest_state(&state_sub).expect("state");
    assert!(
        (s.q[5] - q_hold).abs() < 0.02 && s.qdot[5].abs() < 0.05,
        "hold did not stop the wrist: {q_hold} -> {} ({} rad/s)",
        s.q[5],
        s.qdot[5]
    );
    drop(cmd_pub);
    drop(plant);
}

/// One demo of this file at a time (each is 3-4 processes on a 2-core machine).
static ONE_DEMO: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Parses `after X s` and the final `|e_lin|` (px) and Cartesian error (mm) of a demo summary.
fn summary_numbers(text: &str) -> (f64, f64, f64) {
    let after = |key: &str| -> f64 {
        let i = text
            .find(key)
            .unwrap_or_else(|| panic!("no `{key}` in {text}"))
            + key.len();
        text[i..]
            .trim_start()
            .split(|c: char| !(c.is_ascii_digit() || c == '.'))
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no number after `{key}` in {text}"))
    };
    (
        after("converged: yes, after"),
        after("final visual error: |e_lin| ="),
        after("Cartesian error:"),
    )
}

/// The adaptive SMC (torque output) regulates the MuJoCo arm in the three-process demo. Bounds
/// from the measurements in the README (converged after 2.8-2.9 s counted from the demo's start,
/// final 0.47 px, 1.18 mm; 4.9 s with one servo interruption on a heavily loaded machine) with a
/// margin: 20 s, 2 px (the demo's own threshold), 5 mm.
#[test]
fn smc_demo_converges_on_the_mujoco_plant() {
    let _one = ONE_DEMO.lock().unwrap_or_else(|e| e.into_inner());
    let python = venv_python();
    let d = TestDomain::new("mj-demo");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--plant",
            "mujoco",
            "--controller",
            "smc",
            "--python",
            &python,
            "--domain",
            &d.name,
            "--timeout",
            "60",
            "--no-plot",
        ])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo --plant mujoco --controller smc failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (t, px, mm) = summary_numbers(&text);
    assert!(t < 20.0, "converged only after {t} s: {text}");
    assert!(px < 2.0, "final |e_lin| {px} px: {text}");
    assert!(mm < 5.0, "final Cartesian error {mm} mm: {text}");
    assert!(text.contains("waiting->servoing x1"), "{text}");
}

/// The MuJoCo plant's command sequence check (`Sequences` in mujoco_plant.py) decides as the
/// Rust plant's `Validator` (ipc_bridge/src/validate.rs) on the same streams: per publisher,
/// serial-number arithmetic across the 64-bit wrap, duplicates, a lower `seq` rejected once and
/// accepted as a restart at the second lower one (a restarted controller keeping its publisher),
/// and the least recently seen of more than 8 publishers forgotten.
#[test]
fn the_mujoco_plant_checks_command_seq_like_the_rust_validator() {
    use rand::{Rng, SeedableRng};
    use vcc_ipc::IpcError;
    use vcc_ipc::ports::PublisherId;
    use vcc_ipc::validate::{JointCommandRules, Validator};

    // Hand-written cases first (origin, seq), then random streams of 10 publishers with
    // increments, repeats, restarts and jumps across the wrap.
    let mut stream: Vec<(u128, u64)> = vec![
        (1, 5),
        (1, 6),
        (1, 6), // duplicate
        (1, 3), // lower: rejected, candidate restart
        (1, 4), // second lower and newer than 3: the restart, accepted
        (1, 5),
        (2, 100), // another publisher: its own sequence
        (1, 2),   // lower: rejected
        (1, 1),   // lower but not newer than 2: rejected, the new candidate
        (1, 2),   // restart from 1
        (3, u64::MAX - 1),
        (3, u64::MAX),
        (3, 0), // wraps: newer
        (3, 1),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    let mut last = [0u64; 10];
    for _ in 0..3000 {
        let o = rng.random_range(0..10usize);
        let s = match rng.random_range(0..10) {
            0 => last[o],                                      // repeat
            1 => last[o].wrapping_sub(rng.random_range(1..5)), // lower
            2 => rng.random(),                                 // anywhere
            3 => last[o].wrapping_add(1 << 63),                // half the circle away
            _ => last[o].wrapping_add(rng.random_range(1..4)),
        };
        last[o] = s;
        stream.push((o as u128 + 10, s));
    }
    let mut v = Validator::<JointCommand>::new(JointCommandRules::UR5);
    let now = monotonic_ns();
    let rust: Vec<String> = stream
        .iter()
        .map(|&(o, seq)| {
            let msg = JointCommand {
                t_ns: now,
                seq,
                mode: CommandMode::Hold as u32,
                joints: 6,
                ..JointCommand::default()
            };
            match v.accept_from(&msg, Some(PublisherId(o)), now) {
                Ok(a) if a.restarted => "restart".into(),
                Ok(_) => "ok".into(),
                Err(IpcError::DuplicateSequence { .. }) => "duplicate".into(),
                Err(IpcError::SequenceNotIncreasing { .. }) => "lower".into(),
                Err(e) => format!("other {e}"),
            }
        })
        .collect();
    let kinds = |r: &[String]| {
        ["ok", "restart", "duplicate", "lower"].map(|k| r.iter().filter(|x| *x == k).count())
    };
    let counts = kinds(&rust);
    assert!(
        counts.iter().all(|&c| c >= 5),
        "streams too tame: {counts:?}"
    );

    let input = serde_json::to_string(
        &stream
            .iter()
            .map(|&(o, s)| (o as u64, s))
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let script = format!(
        "import json, sys\nsys.path.insert(0, {PY_DIR:?})\nimport mujoco_plant as m\n\
         s = m.Sequences()\nout = []\nfor o, q in json.load(sys.stdin):\n    \
         why, r = s.accept(q, o)\n    \
         out.append('restart' if r else 'ok' if not why else \
         'duplicate' if why.startswith('duplicate') else 'lower')\nprint(json.dumps(out))\n"
    );
    let mut child = Command::new(venv_python())
        .args(["-c", &script])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run python");
    use std::io::Write as _;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let python: Vec<String> = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(python.len(), rust.len());
    for (i, (r, p)) in rust.iter().zip(&python).enumerate() {
        assert_eq!(
            r,
            p,
            "sample {i} {:?}: Rust {r}, Python {p} (streams so far {:?})",
            stream[i],
            &stream[..=i.min(20)]
        );
    }
    eprintln!("seq policy: {counts:?} of ok/restart/duplicate/lower agree on both sides");
}

fn number_after(text: &str, key: &str) -> Option<f64> {
    let rest = &text[text.find(key)? + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// The adaptive SMC follows the moving target marker on the MuJoCo plant
/// (`vcc demo --plant mujoco --perception aruco --track --controller smc`, a short window: 3 s of
/// settling, 8 s scored). Measured in the README's run (20 s window, load average 17 on 2
/// cores): RMS 13.2 px against 34.5 px for an arm left at its start (the demo's motionless-arm
/// baseline over the same frames), 0.38x. Bounds: below 0.75x that baseline (an arm ignoring the
/// target scores 1x) and below 40 px (tests/ipc_track.rs's bound on the built-in plant).
#[test]
fn smc_tracks_the_moving_target_on_the_mujoco_plant() {
    let _one = ONE_DEMO.lock().unwrap_or_else(|e| e.into_inner());
    let python = venv_python();
    let d = TestDomain::new("mj-track");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--plant",
            "mujoco",
            "--perception",
            "aruco",
            "--track",
            "--controller",
            "smc",
            "--track-settle",
            "3",
            "--track-duration",
            "8",
            "--python",
            &python,
            "--domain",
            &d.name,
            "--timeout",
            "90",
            "--no-plot",
        ])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo --plant mujoco --track --controller smc failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("window complete"), "{text}");
    let rms = number_after(&text, "|e_lin| RMS ").unwrap_or(f64::INFINITY);
    let still = number_after(&text, "an arm left at its start: RMS ").unwrap_or(0.0);
    let frames = number_after(&text, "settling, ").unwrap_or(0.0);
    let idle = number_after(&text, "frames not servoing ").unwrap_or(f64::INFINITY);
    eprintln!(
        "tracking on MuJoCo: RMS {rms} px, motionless {still} px, {frames} frames, {idle} idle"
    );
    assert!(frames >= 60.0, "only {frames} frames scored: {text}");
    assert!(
        idle <= 0.8 * frames,
        "{idle} of {frames} frames not servoing: {text}"
    );
    assert!(
        rms < 0.75 * still && rms < 40.0,
        "tracking RMS {rms} px against {still} px for a motionless arm: {text}"
    );
}

/// The 7-joint Franka Panda regulates on the MuJoCo plant (`vcc demo --robot robots/panda.urdf
/// --plant mujoco`: the redundant kinematic law's velocity commands through the driver's
/// joint-velocity PI on MuJoCo's dynamics, with the built-in plant's mass, payload and friction
/// mismatch): converged under 2 px / 1 deg with every joint state inside the model's position and
/// speed limits ([`ipc_support::seven_joint_demo_converges`]), on MuJoCo (its log says so).
#[test]
fn the_panda_regulates_on_the_mujoco_plant_with_joint_limits_respected() {
    let _one = ONE_DEMO.lock().unwrap_or_else(|e| e.into_inner());
    let python = venv_python();
    let panda = format!("{ROBOTS}/panda.urdf");
    let text = ipc_support::seven_joint_demo_converges(
        "mj-panda",
        &["--robot", &panda, "--plant", "mujoco", "--python", &python],
    );
    let log = text
        .lines()
        .find_map(|l| l.split("logs in ").nth(1))
        .expect("the demo names its logs");
    let robot = std::fs::read_to_string(std::path::Path::new(log).join("sim-robot.log"))
        .unwrap_or_default();
    assert!(
        robot.contains("MuJoCo") && robot.contains("--joints=7"),
        "{robot}"
    );
}
