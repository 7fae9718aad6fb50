//! Real-time process set-up on Linux (notes-iceoryx2-and-rt.md §9): memory locking, CPU
//! affinity, `SCHED_FIFO`, absolute-deadline sleeps on `CLOCK_MONOTONIC`, stack pre-faulting,
//! and a description of the machine for reports.
//!
//! Every function here is a thin wrapper around one libc call. Each `unsafe` block states why the
//! call is sound; none of them hands the kernel a pointer that outlives the call.

use std::io;

/// Nanoseconds per second.
pub const NS_PER_S: i64 = 1_000_000_000;

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: locks every page mapped now and later (heap, stacks,
/// shared memory) so the hot loop does not take major page faults. Needs `RLIMIT_MEMLOCK` large
/// enough (or `CAP_IPC_LOCK`).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes only an integer flag set and touches no memory of ours; on failure
    // it returns -1 and sets errno, which `last_os_error` reads immediately after.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pins the **calling thread** to CPU `cpu` (`sched_setaffinity(0, ...)`).
pub fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    // `CPU_SET` indexes a fixed 1024-bit array: refuse larger indices before calling it.
    if cpu >= 8 * std::mem::size_of::<libc::cpu_set_t>() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPU index {cpu} is beyond the cpu_set_t bit set"),
        ));
    }
    // SAFETY: `cpu_set_t` is a plain bit array for which all-zero is a valid (empty) value.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a valid, exclusively borrowed cpu_set_t and `cpu` is in range (checked
    // above), so CPU_ZERO/CPU_SET only write inside it.
    unsafe {
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
    }
    // SAFETY: the pointer and size describe `set`, which lives across the call; the kernel only
    // reads it. pid 0 means the calling thread.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Switches the **calling thread** to `SCHED_FIFO` at `priority` (1..=99; keep it below 99, the
/// kernel's own threads). `EPERM` without `CAP_SYS_NICE` or `RLIMIT_RTPRIO`.
pub fn set_fifo(priority: i32) -> io::Result<()> {
    // SAFETY: sched_get_priority_{min,max} take an integer policy and read no memory of ours.
    let (lo, hi) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < lo || priority > hi {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("SCHED_FIFO priority {priority} is outside {lo}..={hi}"),
        ));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param living across the call; the kernel only reads it.
    // pid 0 means the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The scheduling policy of the calling thread, as a name (`SCHED_OTHER`, `SCHED_FIFO`, ...).
pub fn current_policy() -> &'static str {
    // SAFETY: sched_getscheduler takes a pid (0 = the calling thread) and reads no memory.
    match unsafe { libc::sched_getscheduler(0) } {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
}

/// `CLOCK_MONOTONIC` now.
#[inline]
pub fn monotonic_now() -> libc::timespec {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, exclusively borrowed timespec that the call fills in;
    // CLOCK_MONOTONIC always exists on Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

/// `a + ns` for a normalised timespec (`0 <= tv_nsec < 1e9`), `ns` of either sign.
#[inline]
pub fn add_ns(a: &libc::timespec, ns: i64) -> libc::timespec {
    let total = a.tv_nsec + ns;
    libc::timespec {
        tv_sec: a.tv_sec + total.div_euclid(NS_PER_S),
        tv_nsec: total.rem_euclid(NS_PER_S),
    }
}

/// A timespec as nanoseconds (negative times as 0).
pub fn timespec_ns(t: &libc::timespec) -> u64 {
    u64::try_from(t.tv_sec * NS_PER_S + t.tv_nsec).unwrap_or(0)
}

/// `a - b` in ns (negative if `a` is earlier).
#[inline]
pub fn diff_ns(a: &libc::timespec, b: &libc::timespec) -> i64 {
    (a.tv_sec - b.tv_sec) * NS_PER_S + (a.tv_nsec - b.tv_nsec)
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `deadline`
/// (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ...)`), restarting after signals. With an
/// absolute deadline a restart cannot drift and a late call returns at once.
#[inline]
pub fn sleep_until(deadline: &libc::timespec) -> io::Result<()> {
    loop {
        // SAFETY: `deadline` is a valid timespec borrowed for the call; with TIMER_ABSTIME the
        // remaining-time pointer is unused, so null is allowed.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                deadline,
                std::ptr::null_mut(),
            )
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            e => return Err(io::Error::from_raw_os_error(e)),
        }
    }
}

/// Touches `bytes` of the current thread's stack so its pages are mapped (and, after
/// [`lock_memory`], locked) before the loop starts (notes §9 item 1).
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(left: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        if left > CHUNK {
            touch(left - CHUNK);
        }
        std::hint::black_box(&buf);
    }
    touch(bytes);
}

/// Set by the `SIGUSR1` handler of [`install_fault_reset_signal`].
static FAULT_RESET_REQUESTED: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_fault_reset_signal(_: libc::c_int) {
    // An atomic store is async-signal-safe.
    FAULT_RESET_REQUESTED.store(true, std::sync::atomic::Ordering::Release);
}

/// Installs a `SIGUSR1` handler that requests a fault reset (the operator's `kill -USR1 <pid>`;
/// the loop takes the request with [`take_fault_reset_request`]).
pub fn install_fault_reset_signal() -> io::Result<()> {
    // SAFETY: sigaction with a zeroed, then filled struct and a handler that only stores an
    // atomic (async-signal-safe); SA_RESTART keeps the other threads' system calls going.
    let rc = unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_fault_reset_signal as *const () as libc::sighandler_t;
        sa.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGUSR1, &sa, std::ptr::null_mut())
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Whether a fault reset was requested since the last call (clears the request; lock-free).
pub fn take_fault_reset_request() -> bool {
    FAULT_RESET_REQUESTED.swap(false, std::sync::atomic::Ordering::AcqRel)
}

/// Whether the kernel is PREEMPT_RT (`/sys/kernel/realtime` reads `1`).
pub fn is_preempt_rt() -> bool {
    std::fs::read_to_string("/sys/kernel/realtime").is_ok_and(|s| s.trim() == "1")
}

/// What a report says about the machine it was measured on.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MachineInfo {
    /// CPU model (`/proc/cpuinfo` "model name").
    pub cpu_model: String,
    /// Online CPUs.
    pub cpus: usize,
    /// The CPU reports the `hypervisor` flag (a virtual machine).
    pub virtualised: bool,
    /// Kernel release (`/proc/sys/kernel/osrelease`).
    pub kernel: String,
    /// Kernel version string (`/proc/sys/kernel/version`), which names PREEMPT / PREEMPT_RT.
    pub kernel_version: String,
    /// `/sys/kernel/realtime` is 1.
    pub preempt_rt: bool,
    /// Current clock source (`tsc`, `kvm-clock`, ...).
    pub clocksource: String,
    /// Cache sizes from sysfs of CPU 0 (`L1d 48K`, `L2 2048K`, ...).
    pub caches: Vec<String>,
}

fn read_trim(path: &str) -> String {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_owned())
        .unwrap_or_default()
}

/// Reads [`MachineInfo`] from procfs and sysfs (missing entries are left empty).
pub fn machine_info() -> MachineInfo {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        cpuinfo
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_owned())
            .unwrap_or_default()
    };
    let mut caches = Vec::new();
    for k in 0..8 {
        let base = format!("/sys/devices/system/cpu/cpu0/cache/index{k}");
        let level = read_trim(&format!("{base}/level"));
        if level.is_empty() {
            break;
        }
        let kind = match read_trim(&format!("{base}/type")).as_str() {
            "Data" => "d",
            "Instruction" => "i",
            _ => "",
        };
        let size = read_trim(&format!("{base}/size"));
        caches.push(format!("L{level}{kind} {size}"));
    }
    MachineInfo {
        cpu_model: field("model name"),
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
        virtualised: field("flags").split_whitespace().any(|f| f == "hypervisor"),
        kernel: read_trim("/proc/sys/kernel/osrelease"),
        kernel_version: read_trim("/proc/sys/kernel/version"),
        preempt_rt: is_preempt_rt(),
        clocksource: read_trim("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
        caches,
    }
}

/// What [`RtRequest::apply`] achieved, for the report.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RtStatus {
    /// `mlockall` succeeded.
    pub memory_locked: bool,
    /// The CPU the thread is pinned to, if pinning was requested and succeeded.
    pub cpu: Option<usize>,
    /// The `SCHED_FIFO` priority in force, if requested and granted.
    pub fifo_priority: Option<i32>,
    /// The thread's policy after set-up.
    pub policy: String,
    /// Warnings (refused requests); the run continues without them.
    pub warnings: Vec<String>,
}

/// Requested real-time set-up of the calling thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtRequest {
    /// Lock memory (`mlockall`).
    pub lock_memory: bool,
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    /// `SCHED_FIFO` at this priority.
    pub fifo: Option<i32>,
    /// Pre-fault this many bytes of stack.
    pub prefault_stack: usize,
}

impl RtRequest {
    /// Applies the request to the calling thread. A refused step (for example `EPERM` for
    /// `SCHED_FIFO`) becomes a warning in the returned status and the rest continues.
    pub fn apply(&self) -> RtStatus {
        let mut st = RtStatus::default();
        if self.lock_memory {
            match lock_memory() {
                Ok(()) => st.memory_locked = true,
                Err(e) => st.warnings.push(format!("mlockall refused: {e}")),
            }
        }
        if self.prefault_stack > 0 {
            prefault_stack(self.prefault_stack);
        }
        if let Some(cpu) = self.cpu {
            match pin_to_cpu(cpu) {
                Ok(()) => st.cpu = Some(cpu),
                Err(e) => st
                    .warnings
                    .push(format!("pinning to CPU {cpu} refused: {e}")),
            }
        }
        if let Some(p) = self.fifo {
            match set_fifo(p) {
                Ok(()) => st.fifo_priority = Some(p),
                Err(e) => st
                    .warnings
                    .push(format!("SCHED_FIFO priority {p} refused: {e}")),
            }
        }
        st.policy = current_policy().to_owned();
        st
    }
}
