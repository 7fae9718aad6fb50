//! `vcc rig tune`, `vcc rig check` and the rig check of `vcc rt --check` end to end on the
//! parallel rig of configs/parallel.toml (1280x720, 12 cm baseline, default R_vl): the tuned
//! virtual camera lowers the worst cond(J_X) over the rig's workspace box at least tenfold and
//! converges in a seeded Monte Carlo; an ill-conditioned goal is refused with exit code 64.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use vcc_rig::tune::{SAMPLES_PER_AXIS, conditioning, sample_points, workspace_of};

const PARALLEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/parallel.toml");

fn vcc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vcc"))
        .args(args)
        .output()
        .expect("the vcc binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A fresh directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vcc-cli-rig-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create a scratch directory");
    d
}

/// `vcc rig tune --rig configs/parallel.toml --out FILE`; returns FILE.
fn tuned_parallel(dir: &Path) -> PathBuf {
    let out_file = dir.join("parallel-tuned.toml");
    let out = vcc(&[
        "rig",
        "tune",
        "--rig",
        PARALLEL,
        "--out",
        out_file.to_str().expect("utf-8 path"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let so = text(&out.stdout);
    assert!(so.contains("before:") && so.contains("after:"), "{so}");
    assert!(
        so.contains(&format!("wrote {}", out_file.display())),
        "{so}"
    );
    out_file
}

#[test]
fn tune_lowers_the_worst_cond_tenfold_and_keeps_the_rest_of_the_file() {
    let dir = scratch("tune");
    let file = tuned_parallel(&dir);
    let before = vcc_rig::resolve_rig_document(PARALLEL).unwrap();
    let after = vcc_rig::resolve_rig_document(file.to_str().unwrap()).unwrap();
    // Everything but R_vl is the input's; the comments are kept.
    assert_eq!(after.name, before.name);
    assert_eq!(after.setup.rig, before.setup.rig);
    assert_eq!(after.setup.world, before.setup.world);
    assert_ne!(after.setup.r_vl, before.setup.r_vl);
    let written = std::fs::read_to_string(&file).unwrap();
    assert!(
        written.contains("# A typical parallel stereo rig"),
        "{written}"
    );
    assert!(
        written.contains("[virtual_camera]\nzyz_deg = ["),
        "{written}"
    );
    // Over the same box (the rig's default workspace), evaluated independently of the command.
    let (b, _) = workspace_of(&before);
    let pts = sample_points(&b, SAMPLES_PER_AXIS);
    let c0 = conditioning(&before.setup.rig, &before.setup.r_vl, &pts, 500.0).unwrap();
    let c1 = conditioning(&after.setup.rig, &after.setup.r_vl, &pts, 500.0).unwrap();
    assert!(c1.all_valid(), "{c1:?}");
    assert!(
        !c0.all_valid(),
        "the default R_vl leaves part of the box invalid: {c0:?}"
    );
    assert!(
        c0.cond_max >= 10.0 * c1.cond_max,
        "worst cond over the valid samples {} (default) vs {} (tuned)",
        c0.cond_max,
        c1.cond_max
    );
    // Without --out or --write nothing is written and the table is printed.
    let out = vcc(&["rig", "tune", "--rig", PARALLEL]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("\n[virtual_camera]"));
    assert!(!text(&out.stdout).contains("wrote"));
    // --write rewrites a TOML file in place; it is refused for a built-in rig.
    let copy = dir.join("copy.toml");
    std::fs::copy(PARALLEL, &copy).unwrap();
    let out = vcc(&["rig", "tune", "--rig", copy.to_str().unwrap(), "--write"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(std::fs::read_to_string(&copy).unwrap(), written);
    let out = vcc(&["rig", "tune", "--rig", "o", "--write"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--out"), "{}", text(&out.stderr));
    let out = vcc(&[
        "rig",
        "tune",
        "--rig",
        PARALLEL,
        "--box",
        "0,0,1.5,0.1,-0.1,0.1",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    // A box behind the cameras cannot be tuned: exit code 1, naming the cause.
    let out = vcc(&[
        "rig",
        "tune",
        "--rig",
        PARALLEL,
        "--box",
        "0,0,0,0.1,0.1,0.1",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("in front of the left camera"),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_tuned_parallel_rig_converges_in_a_seeded_monte_carlo() {
    let dir = scratch("mc");
    let file = tuned_parallel(&dir);
    let json = dir.join("mc.json");
    // No --box: the Monte Carlo draws from the rig's workspace box, facing both cameras.
    let out = vcc(&[
        "montecarlo",
        "--rig",
        file.to_str().unwrap(),
        "--n",
        "400",
        "--seed",
        "7",
        "--conditions",
        "nominal",
        "--methods",
        "vcc_tri_log",
        "--quiet",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let res: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let st = &res["stats"][0];
    assert_eq!(st["method"], "vcc_tri_log");
    assert_eq!(st["n"], 400);
    let conv = st["converged_pct"].as_f64().unwrap();
    assert!(conv >= 99.0, "converged {conv} %: {st}");
    assert_eq!(st["near_singular_pct"].as_f64(), Some(0.0), "{st}");
    // The sampled start positions lie in the rig's default box (+-0.1 m around (0, 0, 1.5)).
    let b = &res["config"]["pose_box"];
    assert_eq!(b["centre"], serde_json::json!([0.0, 0.0, 1.5]));
    assert_eq!(b["half"], serde_json::json!([0.1, 0.1, 0.1]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_recommends_tuning_the_parallel_rig_and_vcc_once_tuned() {
    let dir = scratch("check");
    let out = vcc(&["rig", "check", "--rig", PARALLEL]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let so = text(&out.stdout);
    assert!(so.contains("J_X valid at 85.7 % of 343 samples"), "{so}");
    assert!(
        so.contains("recommendation: tune the virtual camera"),
        "{so}"
    );
    assert!(
        so.contains(&format!("vcc rig tune --rig {PARALLEL} --write")),
        "{so}"
    );
    let file = tuned_parallel(&dir);
    let out = vcc(&["rig", "check", "--rig", file.to_str().unwrap()]);
    let so = text(&out.stdout);
    assert!(so.contains("J_X valid at 100.0 % of 343 samples"), "{so}");
    assert!(so.contains("recommendation: VCC"), "{so}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vcc_rt_check_refuses_the_ill_conditioned_goal_of_the_untuned_rig() {
    let dir = scratch("rt");
    let tuned = tuned_parallel(&dir);
    let far = far_base(PARALLEL);
    let cfg = |name: &str, rig: &Path| {
        let p = dir.join(name);
        std::fs::write(&p, format!("rig = \"{}\"\n{far}", rig.display())).unwrap();
        p
    };
    let untuned_cfg = cfg("untuned.toml", Path::new(PARALLEL));
    let out = vcc(&["rt", "--config", untuned_cfg.to_str().unwrap(), "--check"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(64), "{err}");
    assert!(err.contains("goal at"), "{err}");
    assert!(err.contains("> safety.cond_enter = 500"), "{err}");
    assert!(err.contains("on rig `parallel`"), "{err}");
    assert!(err.contains("vcc rig tune --rig"), "{err}");
    // The report is printed before the refusal.
    assert!(
        text(&out.stdout).contains("recommendation: tune the virtual camera"),
        "{}",
        text(&out.stdout)
    );
    let tuned_cfg = cfg("tuned.toml", &tuned);
    let out = vcc(&["rt", "--config", tuned_cfg.to_str().unwrap(), "--check"]);
    let so = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(so.contains("recommendation: VCC"), "{so}");
    assert!(so.contains("configuration OK"), "{so}");
    // `vcc rig check --config` prints the same report as `vcc rt --check`.
    let out = vcc(&["rig", "check", "--config", tuned_cfg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        so.starts_with(&text(&out.stdout)),
        "{so}\n---\n{}",
        text(&out.stdout)
    );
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
