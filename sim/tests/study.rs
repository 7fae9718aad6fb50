//! A small seeded Monte Carlo study per rig (docs/method.md §9 protocol, n = 50) asserting the outcomes
//! measured with this code, thread-count independence, and the JSON/CSV schemas parsed back.

use vcc_core::rigs::builtin;
use vcc_core::servo::Method;
use vcc_sim::csv_out::{HEADER, write_runs};
use vcc_sim::montecarlo::{Condition, PoseBox, Stats, StudyConfig, StudyResult, run_study};
use vcc_sim::scenario::{RunConfig, paper_poses, run};

fn study(rig: &str, n: usize, conditions: &[Condition], threads: usize) -> StudyResult {
    let setup = builtin(rig).unwrap();
    let cfg = StudyConfig::protocol(n, 7, PoseBox::builtin(rig).unwrap());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| run_study(rig, &setup, &cfg, &Method::ALL, conditions, &|| {}))
        .unwrap()
}

fn stat<'a>(r: &'a StudyResult, method: &str, c: Condition) -> &'a Stats {
    r.stats
        .iter()
        .find(|s| s.method == method && s.condition == c)
        .unwrap()
}

fn conv(r: &StudyResult, method: &str) -> f64 {
    stat(r, method, Condition::Nominal).converged_pct
}

#[test]
fn rig_o_everything_but_the_printed_law_converges() {
    let r = study("o", 50, &[Condition::Nominal], 2);
    for m in Method::ALL {
        let c = conv(&r, m.name());
        if m.name() == "vcc_paper_printed" {
            assert_eq!(c, 0.0, "{}", m.name());
        } else {
            assert_eq!(c, 100.0, "{}", m.name());
        }
    }
}

#[test]
fn rig_a_visual_space_frames_fail_and_metric_frames_converge() {
    // Measured (seed 7, n = 50): vcc_log 26 %, vcc_paper_T 12 %, metric frames and the classical
    // mean/desired laws 100 %, classical_current 90 % (8 % stuck).
    let r = study("a", 50, &[Condition::Nominal], 2);
    for m in [
        "classical",
        "classical_desired",
        "vcc_undist_log",
        "vcc_tri_eulerT",
        "vcc_tri_log",
    ] {
        assert_eq!(conv(&r, m), 100.0, "{m}");
    }
    assert!(conv(&r, "vcc_log") < 50.0);
    assert!(conv(&r, "vcc_paper_T") < 30.0);
    assert_eq!(conv(&r, "vcc_paper_printed"), 0.0);
    let cur = stat(&r, "classical_current", Condition::Nominal);
    assert!(cur.converged_pct < 100.0 && cur.stuck_pct > 0.0);
}

#[test]
fn tripod_only_metric_vcc_frames_and_classical_mean_or_desired_converge_everywhere() {
    // Measured (seed 7, n = 50): tri frames and classical mean/desired 100 %, undist 70 %,
    // classical_current 58 % with 42 % stuck (local minima), gs/raw visual frames 0 %.
    let r = study("tripod", 50, &[Condition::Nominal], 2);
    for m in [
        "classical",
        "classical_desired",
        "vcc_tri_eulerT",
        "vcc_tri_log",
    ] {
        assert_eq!(conv(&r, m), 100.0, "{m}");
    }
    for m in ["vcc_paper_printed", "vcc_paper_T", "vcc_log"] {
        assert_eq!(conv(&r, m), 0.0, "{m}");
    }
    let cur = stat(&r, "classical_current", Condition::Nominal);
    assert!(
        cur.stuck_pct > 20.0,
        "classical_current stuck {}",
        cur.stuck_pct
    );
    assert!((50.0..90.0).contains(&conv(&r, "vcc_undist_log")));
}

#[test]
fn results_do_not_depend_on_the_thread_count_and_json_round_trips() {
    let c = [Condition::Calib, Condition::Noise];
    let one = study("o", 4, &c, 1);
    let two = study("o", 4, &c, 2);
    let j1 = serde_json::to_string(&one).unwrap();
    assert_eq!(j1, serde_json::to_string(&two).unwrap());
    let back: StudyResult = serde_json::from_str(&j1).unwrap();
    assert_eq!(back.runs.len(), 4 * 2 * Method::ALL.len());
    assert_eq!(back.stats.len(), 2 * Method::ALL.len());
    // noise moves the final state off the exact goal
    let noisy = stat(&back, "vcc_tri_log", Condition::Noise);
    assert!(noisy.p95_final_pos_mm > 0.0);
}

#[test]
fn scenario_csv_is_deterministic_and_parses_back() {
    let s = builtin("o").unwrap();
    let (a, b) = paper_poses(&s);
    let cfg = RunConfig {
        dt: 0.01,
        duration: 1.0,
        noise_px: 0.5,
        noise_seed: 3,
        ..RunConfig::default()
    };
    let write = || {
        let runs: Vec<_> = [Method::ALL[0], Method::ALL[8]]
            .iter()
            .map(|&m| run(&s, &s, m, a, b, &cfg).unwrap())
            .collect();
        let mut buf = Vec::new();
        write_runs(&mut buf, &s, &runs).unwrap();
        buf
    };
    let bytes = write();
    assert_eq!(bytes, write(), "same seed, same CSV bytes");
    let mut rd = csv::Reader::from_reader(bytes.as_slice());
    let header: Vec<String> = rd.headers().unwrap().iter().map(str::to_owned).collect();
    assert_eq!(header, HEADER);
    let mut rows = 0;
    for rec in rd.records() {
        let rec = rec.unwrap();
        assert_eq!(rec.len(), HEADER.len());
        for field in rec.iter().skip(1).take(HEADER.len() - 2) {
            field.parse::<f64>().unwrap();
        }
        rows += 1;
    }
    assert_eq!(rows, 2 * 101);
}
