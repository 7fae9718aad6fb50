//! The MuJoCo plant (`vcc sim-robot --backend mujoco`, ipc_bridge/python/mujoco_plant.py):
//!
//! * MuJoCo's mass matrix, gravity torques and tip pose of the shipped URDFs agree with the
//!   project's model of the same files (vcc-arm + vcc-core) at several joint angles: the URDF
//!   was loaded as intended (frames, inertials, armature);
//! * the plant takes commands like the built-in one: the lease holder's torque commands are
//!   applied and echoed (`last_command_seq`, `mode`, `lease_session`), another session's are
//!   refused, and it falls back to hold when the commands stop;
//! * the adaptive sliding-mode controller converges on it in the three-process demo.
//!
//! Needs the venv of ipc_bridge/python/setup_venv.sh (created on first use, as the other Python
//! tests do).

mod ipc_support;

use std::process::Command;
use std::time::Duration;

use ipc_support::{PY_DIR, TestDomain, VCC, VccProcess, venv_python, wait_for};
use vcc_core::{Mat6, Vec6};
use vcc_ipc::Topic;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState};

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
    for q in QS {
        cmd.arg(format!("--q={}", list(&q)));
    }
    let out = cmd.output().expect("run mujoco_plant.py");
    assert!(
        out.status.success(),
        "mujoco_plant.py --print-dynamics failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rows = rows.as_array().expect("a list");
    assert_eq!(rows.len(), QS.len());
    let num = |v: &serde_json::Value| v.as_f64().expect("a number");
    for (q, row) in QS.iter().zip(rows) {
        let q = Vec6::from(*q);
        let m_ref = arm.chain.mass_matrix(&q).unwrap() + Mat6::from_diagonal(&arm.armature);
        let g_ref = arm.chain.gravity(&q).unwrap();
        let f_ref = arm.chain.flange(&q).unwrap();
        let m = Mat6::from_fn(|i, k| num(&row["mass_matrix"][i][k]));
        let g = Vec6::from_fn(|i, _| num(&row["gravity"][i]));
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
