//! `vcc bench` smoke tests (issue 7): the worst-case harness, its cold-cache variant, the jitter
//! loop and the untimed count mode run end to end and write well-formed reports. Nothing about
//! wall-clock time is asserted (notes-iceoryx2-and-rt.md §8): only keys, counts and the order of
//! the percentiles.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn vcc(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_vcc"))
        .args(args)
        .output()
        .expect("the vcc binary runs");
    assert!(
        out.status.success(),
        "vcc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("vcc-bench-{}-{name}", std::process::id()))
}

fn read_json(path: &PathBuf) -> Value {
    let text = std::fs::read_to_string(path).expect("the report was written");
    std::fs::remove_file(path).ok();
    serde_json::from_str(&text).expect("valid JSON")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` is not a number in {v}"))
}

/// min <= p50 <= p90 <= p99 <= p99.9 <= p99.99 <= max, all positive, and `count` samples.
fn assert_monotone(s: &Value, count: f64) {
    let keys = ["min", "p50", "p90", "p99", "p99_9", "p99_99", "max"];
    let v: Vec<f64> = keys.iter().map(|k| num(s, k)).collect();
    assert!(v[0] >= 1.0, "{s}");
    assert!(v.windows(2).all(|w| w[0] <= w[1]), "not monotone: {s}");
    assert_eq!(num(s, "count"), count, "{s}");
    assert!(num(s, "mean").is_finite());
}

#[test]
fn worst_case_smoke_run_writes_a_consistent_report() {
    let json = tmp("wc.json");
    let md = tmp("wc.md");
    let out = vcc(&[
        "bench",
        "worst-case",
        "--steps",
        "2000",
        "--json",
        json.to_str().unwrap(),
        "--markdown",
        md.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| `vcc_tri_log` |"), "{stdout}");
    let markdown = std::fs::read_to_string(&md).expect("markdown written");
    std::fs::remove_file(&md).ok();
    assert!(markdown.contains("p99.99"));
    let j = read_json(&json);
    assert_eq!(j["kind"], "worst-case");
    for key in [
        "machine",
        "rt",
        "config",
        "timer_overhead_ns",
        "laws",
        "ratios",
    ] {
        assert!(!j[key].is_null(), "missing `{key}`");
    }
    assert_eq!(j["config"]["steps"], 2000);
    assert_eq!(j["config"]["cold"], false);
    assert_eq!(
        j["config"]["cond_exact_above"], 300.0,
        "vcc-rt's default cond_exit"
    );
    assert!(j["machine"]["kernel"].is_string());
    let laws = j["laws"].as_array().expect("laws");
    let names: Vec<&str> = laws.iter().map(|l| l["law"].as_str().unwrap()).collect();
    let list = String::from_utf8(vcc(&["bench", "list"]).stdout).unwrap();
    assert_eq!(
        names,
        list.lines().collect::<Vec<_>>(),
        "`all` = `bench list`"
    );
    for l in laws {
        assert_eq!(num(l, "ok") + num(l, "failed"), 2000.0, "{l}");
        assert_monotone(&l["ns"], 2000.0);
    }
    // every classical variant x every VCC preset (the six of §6 and the least-squares ones)
    let classical = vcc_core::servo::Method::ALL
        .iter()
        .filter(|m| matches!(m, vcc_core::servo::Method::Classical(_)))
        .count();
    let vcc_presets = vcc_core::servo::Method::ALL.len() - classical;
    assert_eq!((classical, vcc_presets), (3, 9));
    let ratios = j["ratios"].as_array().expect("ratios");
    assert_eq!(ratios.len(), classical * vcc_presets);
    assert!(ratios.iter().all(|r| num(r, "p50") > 0.0));
}

#[test]
fn cold_cache_run_on_one_law() {
    let json = tmp("cold.json");
    vcc(&[
        "bench",
        "worst-case",
        "--steps",
        "300",
        "--law",
        "vcc_tri_log",
        "--cold",
        "--evict-mib",
        "4",
        "--cpu",
        "0",
        "--json",
        json.to_str().unwrap(),
    ]);
    let j = read_json(&json);
    assert_eq!(j["config"]["cold"], true);
    assert_eq!(j["config"]["evict_bytes"], 4 << 20);
    assert_eq!(j["laws"].as_array().map(Vec::len), Some(1));
    assert_monotone(&j["laws"][0]["ns"], 300.0);
    assert_eq!(j["ratios"].as_array().map(Vec::len), Some(0));
}

#[test]
fn jitter_loop_without_cyclictest() {
    let json = tmp("jitter.json");
    vcc(&[
        "bench",
        "jitter",
        "--seconds",
        "1",
        "--period-us",
        "2000",
        "--no-cyclictest",
        "--json",
        json.to_str().unwrap(),
    ]);
    let j = read_json(&json);
    assert_eq!(j["kind"], "jitter");
    assert_eq!(j["config"]["samples"], 500);
    assert_eq!(j["loop"]["counts"]["samples"], 500);
    assert_monotone(&j["loop"]["lateness_ns"], 500.0);
    assert!(j["cyclictest"].is_null());
}

#[test]
fn count_mode_and_bad_arguments() {
    let out = vcc(&["bench", "count", "--law", "classical", "--steps", "50"]);
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.starts_with("classical: 50 untimed steps (50 ok, 0 failed)"),
        "{s}"
    );
    for bad in [
        &["bench", "worst-case", "--law", "nope"][..],
        &["bench", "worst-case", "--steps", "0"],
        &["bench", "worst-case", "--fifo", "99"],
        &["bench", "count"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_vcc"))
            .args(bad)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
    }
}
