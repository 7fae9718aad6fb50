//! # vcc-rt
//!
//! The real-time visual-servo loop of vcc-servo (notes-iceoryx2-and-rt.md §9; the `vcc-rt`
//! binary in the root package builds the rig and the robot model and calls [`app::run`]):
//!
//! * [`config`]: the TOML configuration, validated at load with errors naming the field;
//! * [`cycle`]: one cycle over pre-allocated state (intake, control law, safety, shaping, the
//!   command) and its iceoryx2 ports; [`target`]: targets set at run time;
//! * [`safety`]: the Waiting -> Servoing -> Holding -> Fault state machine; [`shaping`]: the
//!   velocity, acceleration and torque limits and the ramp to standstill;
//! * [`app`]: the process (real-time set-up, loop and status threads, shutdown, exit codes);
//! * [`os`]: memory locking, CPU affinity, `SCHED_FIFO`, absolute-deadline sleeps on
//!   `CLOCK_MONOTONIC`, stack pre-faulting and a description of the machine;
//! * [`bench`](mod@bench): the worst-case timing harness (pre-sized hdrhistogram, cache eviction between
//!   steps, timer overhead), the 1 kHz wake-up jitter loop and a `cyclictest` runner.
//!
//! Linux only. The `unsafe` blocks are libc calls in [`os`], each with its justification.

pub mod app;
pub mod bench;
pub mod config;
pub mod cycle;
pub mod os;
pub mod safety;
pub mod shaping;
pub mod target;
