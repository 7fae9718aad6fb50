//! The UR5 read from `robots/ur5.urdf` (vcc-arm) reproduces the built-in UR5's scenario CSVs:
//! regulation and tracking, SMC with adaptation, on rig O with the default mismatched plant and
//! cameras. The kinematics of the URDF chain are bit-identical to `Chain::ur5()`; its inertials
//! pass through the URDF's decimal link frames (links 1, 4, 5 are turned by `alpha = +-pi/2`,
//! `cos(pi/2) = 6.1e-17`) and differ by at most 2.8e-17, which the closed loop amplifies: the
//! unrounded records are compared relative to their magnitude and the CSV fields in units of their
//! last printed digit. (The DH-table UR5, `robots/ur5_dh.toml`, is bit-identical: vcc-arm's
//! `urdf_load` test.)

use std::path::PathBuf;
use vcc_arm::ArmModel;
use vcc_core::Vec6;
use vcc_core::rigs::rig_o;
use vcc_core::robot::Chain;
use vcc_core::robot::ur5::{ARMATURE, tuned_smc};
use vcc_sim::ur5_scenario::{
    ControllerKind, GoalOffset, Task, Ur5Config, Ur5Record, Ur5Run, Ur5Scene, run_arm, run_ur5,
    write_csv,
};

fn run_of(task: Task, arm: Option<&Chain>) -> Ur5Run {
    let s = rig_o().unwrap();
    let scene = Ur5Scene::new("o", s, s).unwrap();
    let mut cfg = Ur5Config::new(ControllerKind::Smc, 2.0);
    cfg.record_every = 10;
    match arm {
        None => run_ur5(&scene, task, &cfg).unwrap(),
        Some(a) => {
            cfg.smc = tuned_smc(a);
            run_arm(&scene, task, &cfg, a, &Vec6::from(ARMATURE)).unwrap()
        }
    }
}

fn csv_of(run: &Ur5Run) -> String {
    let mut out = Vec::new();
    write_csv(&mut out, run).unwrap();
    String::from_utf8(out).unwrap()
}

/// Every number of a record, in a fixed order.
fn fields(r: &Ur5Record) -> Vec<f64> {
    let mut v = vec![r.t, r.pos_err_mm, r.ang_err_deg, r.theta_dev, r.speed_scale];
    for x in [&r.q, &r.qdot, &r.tau, &r.qdot_cmd, &r.e, &r.masses] {
        v.extend(x.iter());
    }
    for x in [
        &r.xs,
        &r.xs_meas,
        &r.xs_des,
        &r.xs_target,
        &r.rot,
        &r.rot_des,
    ] {
        v.extend(x.iter());
    }
    v
}

/// `(differing fields, largest difference in units of the field's last printed digit)` of two
/// CSVs with the same shape.
fn csv_difference(a: &str, b: &str) -> (usize, f64) {
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(la.len(), lb.len(), "row counts");
    let (mut n, mut worst) = (0, 0.0f64);
    for (ra, rb) in la.iter().zip(lb.iter()) {
        for (x, y) in ra.split(',').zip(rb.split(',')) {
            if x == y {
                continue;
            }
            let (u, v) = (x.parse::<f64>().unwrap(), y.parse::<f64>().unwrap());
            // the unit of the last printed digit: fixed `{:.9}` / `{:.6}` or `{:.6e}`
            let unit = match x.split_once('e') {
                Some((m, e)) => {
                    let digits = m.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
                    10f64.powi(e.parse::<i32>().unwrap() - digits)
                }
                None => 10f64.powi(-(x.split_once('.').map_or(0, |(_, f)| f.len()) as i32)),
            };
            n += 1;
            worst = worst.max((u - v).abs() / unit);
        }
    }
    (n, worst)
}

#[test]
fn the_urdf_ur5_reproduces_the_scenario_csvs() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robots/ur5.urdf");
    let arm = ArmModel::load(&path, None).unwrap();
    let theta_diff = (arm.chain.theta() - Chain::ur5().theta()).amax();
    for task in [Task::Regulate(GoalOffset::default()), Task::paper_track()] {
        let (builtin, urdf) = (run_of(task, None), run_of(task, Some(&arm.chain)));
        assert!(builtin.records.len() > 100);
        assert_eq!(builtin.records.len(), urdf.records.len());
        let mut raw = 0.0f64;
        for (a, b) in builtin.records.iter().zip(urdf.records.iter()) {
            assert_eq!(a.error, b.error);
            assert_eq!(a.torque_saturated, b.torque_saturated);
            for (x, y) in fields(a).iter().zip(fields(b).iter()) {
                // relative to the field's magnitude (torques reach 10^2 N m), absolute below 1
                raw = raw.max((x - y).abs() / x.abs().max(1.0));
            }
        }
        let (ca, cb) = (csv_of(&builtin), csv_of(&urdf));
        let (n, units) = csv_difference(&ca, &cb);
        let total: usize = ca.lines().map(|l| l.split(',').count()).sum();
        println!(
            "{}: parameters differ by {theta_diff:e}; unrounded records by at most {raw:e} (relative); CSV \
             {} bytes identical: {}, {n} of {total} fields differ, by at most {units} unit(s) \
             of their last printed digit",
            task.name(),
            ca.len(),
            ca == cb
        );
        // measured 2.8e-12 (regulation): the 2.8e-17 parameter differences grow in the 2 s closed
        // loop with adaptation; the DH-table UR5 (robots/ur5_dh.toml) is bit-identical instead
        assert!(raw <= 1e-11, "{raw}");
        // a differing printed field is a rounding flip of the last digit, nothing more
        assert!(units <= 1.0 + 1e-6, "{units}");
    }
}

/// The shipped UR10e regulates in the simulator: the same scenario as the UR5's (rig O, the
/// default plant mismatch: 20 % heavier links, 1 kg payload, friction; 30 Hz cameras with
/// latency, noise and drops), the base placed so that the UR10e's flange at `Q_START` puts the
/// marker at the scene's start, the tuned SMC gains of the UR5 with the UR10e's own parameters,
/// limits and default armature.
#[test]
fn the_ur10e_regulates_in_the_simulator() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robots/ur10e.urdf");
    let arm = ArmModel::load(&path, None).unwrap();
    let s = rig_o().unwrap();
    let mut scene = Ur5Scene::new("o", s, s).unwrap();
    scene.base =
        vcc_core::robot::placement::placement_for(&arm.chain, &scene.start, &scene.mount).unwrap();
    let mut cfg = Ur5Config::new(ControllerKind::Smc, 3.0);
    cfg.record_every = 0;
    cfg.smc = tuned_smc(&arm.chain);
    cfg.smc.armature = arm.armature;
    cfg.plant.armature = arm.armature;
    let run = run_arm(
        &scene,
        Task::Regulate(GoalOffset::default()),
        &cfg,
        &arm.chain,
        &arm.armature,
    )
    .unwrap();
    let m = &run.metrics;
    println!(
        "ur10e regulate: final {:.3} px {:.3} mm {:.3} deg, settle {:?}, max tau {:?}, sat {}, errors {}",
        m.final_px,
        m.final_mm,
        m.final_deg,
        m.settle_time,
        m.max_tau.as_slice(),
        m.torque_saturated_ticks,
        m.controller_errors
    );
    assert!(m.final_px < 1.0, "{}", m.final_px);
    assert!(m.final_deg < 1.0, "{}", m.final_deg);
    assert!(m.settle_time.is_some());
    assert_eq!(m.controller_errors, 0);
}
