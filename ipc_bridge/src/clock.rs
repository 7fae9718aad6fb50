//! The message clock: `CLOCK_MONOTONIC` in nanoseconds, the same clock as Python's
//! `time.monotonic_ns()` and C's `clock_gettime(CLOCK_MONOTONIC, ..)`, shared by all processes
//! on the machine.

/// Now on `CLOCK_MONOTONIC`, ns. A vDSO call: no allocation, no blocking, no system call on
/// x86-64 Linux.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux, so the
    // call cannot fail (on failure `ts` stays zero, which reads as a very old time).
    #[allow(unsafe_code)]
    let _ = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let secs = u64::try_from(ts.tv_sec).unwrap_or(0);
    let nanos = u64::try_from(ts.tv_nsec).unwrap_or(0);
    secs.saturating_mul(1_000_000_000).saturating_add(nanos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_and_matches_std() {
        let a = monotonic_ns();
        let t0 = std::time::Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = monotonic_ns();
        let dt = u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
        assert!(b > a);
        // Both are CLOCK_MONOTONIC: the two intervals agree to well within the 5 ms slept.
        assert!((b - a).abs_diff(dt) < 5_000_000, "{} vs {}", b - a, dt);
    }
}
