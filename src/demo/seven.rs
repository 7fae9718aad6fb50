//! `vcc demo` with a 7-joint arm (`--robot robots/panda.urdf`): `vcc sim-robot` (the 7-joint
//! kinematic plant), `vcc sim-camera` (30 Hz features of the true marker pose) and `vcc rt` (the
//! redundant kinematic law, [`vcc_rt::redundant`]) as three processes, the demo watching the
//! true marker pose and the joint states.
//!
//! Converged: `|e_lin| < 2 px` and the orientation error `< 1 deg` held for 1 s while vcc-rt's
//! `ControllerStatus` says `Running` (as for 6 joints: the 7-joint loop runs in the same process
//! driver, `vcc_rt::app::run`).
//! Joint limits: every joint state is checked against the model's position and speed limits;
//! the summary reports the violations (expected 0) and the smallest distance to a position
//! limit. Only `--perception sim` (`--plant builtin` or `mujoco`), no `--track` (see the module
//! [`vcc_rt::redundant`] for what remains).

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use vcc_core::Vec3;
use vcc_ipc::msgs::{ControllerState, ControllerStatus, JointState, MarkerPose};
use vcc_ipc::{Domain, Topic};
use vcc_rt::config::Config;
use vcc_rt::redundant::{JOINTS7, resolve_redundant};
use vcc_rt::setup;

use super::{
    DemoError, DemoOptions, DemoOutcome, Perception, Plant, Proc, errors, remove_domain_files,
    start_node, vcc_ipc_sleep,
};

/// Joint-limit statistics of a 7-joint demo run, from the published joint states.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointLimitReport {
    /// Joint states checked.
    pub states: u64,
    /// Joint states with a position outside the model's limits (expected 0).
    pub position_violations: u64,
    /// Joint states with a speed above the model's limit (expected 0).
    pub speed_violations: u64,
    /// The smallest distance of a joint to one of its position limits, rad.
    pub min_distance: f64,
    /// The joint of that distance (1-based).
    pub min_joint: usize,
}

/// Runs the 7-joint demo with the configuration `text` (parsed as `cfg`, relative paths
/// against `dir`) in `domain`, logs and the effective configuration in `tmp`.
pub(super) fn run(
    args: &DemoOptions,
    out: &mut dyn Write,
    text: &str,
    cfg: &Config,
    dir: &Path,
    tmp: &Path,
    domain: &Domain,
) -> Result<DemoOutcome, DemoError> {
    let usage = |what: &str, e: &dyn std::fmt::Display| DemoError::Usage(format!("{what}: {e}"));
    if args.perception != Perception::Sim || args.track {
        return Err(DemoError::Usage(
            "a 7-joint arm runs with --perception sim only, without --track (not built yet)"
                .to_owned(),
        ));
    }
    if let Some(k) = args.controller
        && k != vcc_core::control::ControllerKind::Kinematic
    {
        return Err(DemoError::Usage(format!(
            "--controller {}: a 7-joint arm runs the redundant kinematic law only (kinematic)",
            k.name()
        )));
    }
    let first = resolve_redundant(cfg, dir).map_err(|e| usage("configuration", &e))?;
    let config_path = tmp.join("rt.toml");
    let effective =
        setup::effective_toml_of(text, &first.rig_spec, &first.base, Some(&first.arm_spec))
            .map_err(|e| usage("configuration", &e))?;
    std::fs::write(
        &config_path,
        format!(
            "# The effective configuration of this vcc demo (7 joints): the rig as an absolute \
             path and the robot base resolved,\n# {}\n{effective}",
            first.base_summary()
        ),
    )?;
    let cfg = Config::load(&config_path).map_err(|e| usage("effective configuration", &e))?;
    let s = resolve_redundant(&cfg, tmp).map_err(|e| usage("effective configuration", &e))?;
    let domain_name = domain.name().to_owned();
    let config_str = config_path.display().to_string();
    let summary_path = tmp.join("summary.json");
    let _ = std::fs::remove_file(&summary_path);
    writeln!(
        out,
        "demo: domain `{domain_name}`, rig `{}` ({}), 7-joint arm `{}`, the redundant kinematic \
         law, {} Hz; logs in {}\ndemo: {}\n\
         demo: configuration of sim-robot, sim-camera and vcc rt: {config_str}",
        s.rig.name,
        s.rig_spec,
        s.arm.name,
        cfg.loop_.rate_hz,
        tmp.display(),
        s.base_summary(),
    )?;
    out.flush()?;
    let vcc = args.vcc_exe.clone();
    let drop_p = args.drop.to_string();
    let python = args
        .python
        .clone()
        .unwrap_or_else(super::default_python)
        .display()
        .to_string();
    let mujoco = ["--backend", "mujoco", "--python", python.as_str()];
    let backend: &[&str] = if args.plant == Plant::Mujoco {
        &mujoco
    } else {
        &[]
    };
    let mut robot = Proc::spawn(
        "sim-robot",
        &vcc,
        &[
            "sim-robot",
            "--domain",
            &domain_name,
            "--config",
            &config_str,
            "--quiet",
        ]
        .into_iter()
        .chain(backend.iter().copied())
        .collect::<Vec<_>>(),
        &tmp.join("sim-robot.log"),
    )?;
    let mut camera = Proc::spawn(
        "sim-camera",
        &vcc,
        &[
            "sim-camera",
            "--domain",
            &domain_name,
            "--config",
            &config_str,
            "--source",
            "robot",
            "--quiet",
            "--drop",
            &drop_p,
        ],
        &tmp.join("sim-camera.log"),
    )?;
    let mut rt = Proc::spawn_rt(
        args,
        &config_path,
        &domain_name,
        &summary_path,
        &tmp.join("vcc-rt.log"),
    )?;

    let node = start_node(domain, "vcc-demo")?;
    let pose_sub = Topic::<MarkerPose>::open(&node, domain)?.subscriber(None)?;
    let joint_sub = Topic::<JointState>::open(&node, domain)?.subscriber(None)?;
    let status_sub = Topic::<ControllerStatus>::open(&node, domain)?.subscriber(None)?;
    let mut running = false;
    let (mut statuses, mut last_state) = (0u64, "none");
    let pos = *s.arm.chain.position_limits();
    let speed = s.arm.chain.limits().speed;
    let mut lim = JointLimitReport {
        min_distance: f64::INFINITY,
        ..JointLimitReport::default()
    };
    let mut samples: Vec<(f64, f64, f64, f64, [f64; JOINTS7])> = Vec::new();
    let mut q_last = [0.0; JOINTS7];
    let mut last = None;
    let mut good_since: Option<Instant> = None;
    let mut converged_at = None;
    let mut failure = None;
    let mut next_print = Duration::from_secs(2);
    let t0 = Instant::now();
    let timeout = Duration::from_secs_f64(args.timeout);
    while t0.elapsed() < timeout {
        if !vcc_ipc_sleep(&node, Duration::from_millis(10))? {
            failure = Some("interrupted".to_owned());
            break;
        }
        for p in [&mut robot, &mut camera, &mut rt] {
            if !p.alive() {
                failure = Some(format!("{} exited", p.name));
            }
        }
        if failure.is_some() {
            break;
        }
        // every joint state since the last look (the subscriber's buffer), for the limits
        while let Ok(Some(j)) = joint_sub.receive() {
            if j.msg.joints as usize != JOINTS7 {
                continue;
            }
            lim.states += 1;
            let mut outside = false;
            let mut fast = false;
            for i in 0..JOINTS7 {
                let q = j.msg.q[i];
                let d = (q - pos.min[i]).min(pos.max[i] - q);
                outside |= d < 0.0;
                fast |= j.msg.qdot[i].abs() > speed[i] * (1.0 + 1e-9);
                if d < lim.min_distance {
                    lim.min_distance = d;
                    lim.min_joint = i + 1;
                }
                q_last[i] = q;
            }
            lim.position_violations += u64::from(outside);
            lim.speed_violations += u64::from(fast);
        }
        while let Ok(Some(st)) = status_sub.receive() {
            running = st.msg.controller_state() == Some(ControllerState::Running);
            statuses += 1;
            last_state = st.msg.state_name();
        }
        let Ok(Some((mp, _))) = pose_sub.receive_latest() else {
            continue;
        };
        let p = Vec3::from(mp.msg.position);
        let r = vcc_ipc::msgs::rotation_matrix(&mp.msg.rotation);
        let Some(e) = errors(&s.model, &s.goal, &s.reference.xs, &p, &r) else {
            continue;
        };
        let t = t0.elapsed().as_secs_f64();
        samples.push((t, e.px, e.deg, e.mm, q_last));
        last = Some(e);
        if e.px < 2.0 && e.deg < 1.0 && running {
            let since = *good_since.get_or_insert_with(Instant::now);
            if since.elapsed() >= Duration::from_secs(1) {
                converged_at = Some(t);
                break;
            }
        } else {
            good_since = None;
        }
        if t0.elapsed() >= next_print {
            next_print += Duration::from_secs(2);
            writeln!(
                out,
                "demo: t = {t:5.1} s  |e_lin| = {:7.2} px  |e_w| = {:6.2} deg",
                e.px, e.deg
            )?;
            out.flush()?;
        }
    }
    drop(pose_sub);
    drop(joint_sub);
    drop(status_sub);
    let rt_code = rt.stop(Duration::from_secs(30));
    camera.stop(Duration::from_secs(5));
    robot.stop(Duration::from_secs(5));
    drop(node);
    if args.domain.is_none() {
        remove_domain_files(domain);
    }
    let summary: Option<serde_json::Value> = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let e = last.unwrap_or_default();
    writeln!(out, "--- vcc demo summary (7 joints) ---")?;
    match converged_at {
        Some(t) => writeln!(out, "converged at t = {t:.2} s")?,
        None => writeln!(
            out,
            "NOT converged within {} s{}",
            args.timeout,
            failure
                .as_ref()
                .map_or(String::new(), |f| format!(" ({f})"))
        )?,
    }
    if let Some((_, px, deg, mm, _)) = samples.first() {
        writeln!(
            out,
            "initial error: |e_lin| = {px:.3} px, orientation {deg:.3} deg, position {mm:.2} mm"
        )?;
    }
    writeln!(
        out,
        "final error: |e_lin| = {:.3} px, orientation {:.3} deg, position {:.2} mm",
        e.px, e.deg, e.mm
    )?;
    writeln!(
        out,
        "joint limits: {} joint states checked, {} outside the position limits, {} above the \
         speed limits; closest to a position limit: {:.4} rad (joint {}); q_final = [{}]",
        lim.states,
        lim.position_violations,
        lim.speed_violations,
        lim.min_distance,
        lim.min_joint,
        q_last
            .iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    writeln!(
        out,
        "vcc-rt status: {statuses} ControllerStatus samples, last state {last_state}"
    )?;
    match &summary {
        // vcc-rt's summary (`vcc_rt::app::Summary`, the same for 6 and 7 joints)
        Some(v) => writeln!(
            out,
            "vcc-rt (exit {rt_code:?}): {} cycles, {} servoing, {} law errors, {} clamped; \
             {} state transitions, final state {}, fault {}; \
             features accepted {}, joint states accepted {} rejected {}; {} late cycles; \
             compute p50/p99/max {} us{}",
            v["cycles"],
            v["servo_cycles"],
            v["controller_errors"],
            v["commands"][2],
            v["transitions"].as_array().map_or(0, |a| a
                .iter()
                .map(|t| t["count"].as_u64().unwrap_or(0))
                .sum::<u64>()),
            v["final_state"],
            v["fault"],
            v["features"][0],
            v["joint_states"][0],
            v["joint_states"][1],
            v["overruns"],
            ["p50", "p99", "max"]
                .iter()
                .map(|k| format!(
                    "{:.1}",
                    v["compute_ns"][k].as_f64().unwrap_or(f64::NAN) / 1e3
                ))
                .collect::<Vec<_>>()
                .join("/"),
            if v["rt"]["warnings"]
                .as_array()
                .is_some_and(|w| !w.is_empty())
            {
                " (no real-time scheduling)"
            } else {
                ""
            }
        )?,
        None => writeln!(
            out,
            "vcc-rt: no summary (see {})",
            tmp.join("vcc-rt.log").display()
        )?,
    }
    if !args.no_plot {
        let csv = args.plot.with_extension("csv");
        let mut text = String::from("t_s,e_lin_px,e_w_deg,e_pos_mm,q1,q2,q3,q4,q5,q6,q7\n");
        for (t, px, deg, mm, q) in &samples {
            let qs: Vec<String> = q.iter().map(|x| format!("{x:.6}")).collect();
            text.push_str(&format!(
                "{t:.4},{px:.4},{deg:.4},{mm:.3},{}\n",
                qs.join(",")
            ));
        }
        std::fs::write(&csv, text)?;
        writeln!(
            out,
            "errors and joints: {} (no plot for 7 joints yet)",
            csv.display()
        )?;
    }
    Ok(DemoOutcome {
        converged_at_s: converged_at,
        failure,
        tracking: None,
        latency: None,
        joint_limits: Some(lim),
    })
}
