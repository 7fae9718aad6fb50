//! `vcc-rt` under a CPU hog: a thread of this test spins at SCHED_FIFO 50 on the CPU the loop
//! is pinned to (`loop.cpu = 0`, `fifo_priority = 10`) for 300 ms, so the loop misses about 300
//! deadlines. With `overrun_policy = "late"` it runs them late, in a row, and more than
//! `max_consecutive_overruns` (20) latch an `overrun_limit` fault (exit code 71); with `"skip"`
//! it re-phases (one overrun, the deadlines counted as skipped) and goes on (exit code 0).
//!
//! Own test binary: cargo runs test binaries one after another, so the hog cannot starve the
//! processes of the other multi-process tests. Without SCHED_FIFO (no privileges) the hog
//! cannot preempt the loop and the assertions are skipped (said on standard error).

mod ipc_support;
mod rt_support;

use std::time::{Duration, Instant};

use ipc_support::{LONG, TestDomain};
use rt_support::{RtProcess, camera, derived_config, robot};

/// Spins on CPU `cpu` at SCHED_FIFO 50 for `ms` milliseconds (the hog stops itself).
fn cpu_hog(cpu: usize, ms: u64) -> std::thread::JoinHandle<bool> {
    std::thread::spawn(move || {
        // SAFETY: plain libc calls on the calling thread with valid, owned arguments.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            let a = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            let p = libc::sched_param { sched_priority: 50 };
            let f = libc::sched_setscheduler(0, libc::SCHED_FIFO, &p);
            a == 0 && f == 0
        };
        let t0 = Instant::now();
        let mut x = 0u64;
        while t0.elapsed() < Duration::from_millis(ms) {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        ok
    })
}

fn hog_config(policy: &str) -> std::path::PathBuf {
    let policy_line = format!("overrun_policy = \"{policy}\"");
    derived_config(
        &format!("hog-{policy}"),
        &[
            ("[loop]\n", "[loop]\ncpu = 0\n"),
            ("fifo_priority = 80", "fifo_priority = 10"),
            ("overrun_policy = \"skip\"", &policy_line),
        ],
    )
}

fn hogged_run(policy: &str) -> (Option<i32>, Vec<String>, bool) {
    let d = TestDomain::new(&format!("rt-hog-{policy}"));
    let _robot = robot(&d);
    let _cam = camera(&d);
    let cfg = hog_config(policy);
    let mut rtp = RtProcess::spawn(&["--config", &cfg.display().to_string(), "--domain", &d.name]);
    rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));
    let privileged = rtp.lines().iter().any(|l| l.contains("policy SCHED_FIFO"));
    let hog_ok = cpu_hog(0, 300).join().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("exits");
    let _ = std::fs::remove_file(&cfg);
    (st.code(), rtp.lines(), privileged && hog_ok)
}

fn summary_number(lines: &[String], prefix: &str, key: &str) -> u64 {
    let l = lines.iter().find(|l| l.starts_with(prefix)).expect(prefix);
    l.split(key)
        .nth(1)
        .and_then(|s| s.trim_start().split([' ', ',', ')']).next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{key} in {l}"))
}

#[test]
fn cpu_hog_with_late_policy_latches_an_overrun_fault() {
    let (code, lines, effective) = hogged_run("late");
    if !effective {
        eprintln!("no SCHED_FIFO here: the hog cannot preempt vcc-rt; skipping the assertions");
        return;
    }
    let overruns = summary_number(&lines, "vcc-rt: ", "Hz (kinematic), ");
    assert!(overruns > 20, "{lines:#?}");
    assert!(
        lines.iter().any(|l| l.contains("-> fault (overrun_limit)")),
        "{lines:#?}"
    );
    assert_eq!(code, Some(71), "{lines:#?}");
}

#[test]
fn cpu_hog_with_skip_policy_skips_deadlines_and_goes_on() {
    let (code, lines, effective) = hogged_run("skip");
    if !effective {
        eprintln!("no SCHED_FIFO here: the hog cannot preempt vcc-rt; skipping the assertions");
        return;
    }
    let overruns = summary_number(&lines, "vcc-rt: ", "Hz (kinematic), ");
    let skipped = summary_number(&lines, "vcc-rt: ", "overruns (");
    assert!(overruns >= 1, "{lines:#?}");
    assert!(skipped >= 100, "{lines:#?}");
    assert!(!lines.iter().any(|l| l.contains("-> fault")), "{lines:#?}");
    assert_eq!(code, Some(0), "{lines:#?}");
}
