//! # vcc-rt
//!
//! The real-time visual-servo loop of vcc-servo (notes-iceoryx2-and-rt.md §9). The `vcc-rt`
//! binary of this package ([`cli`]) reads the rig ([`vcc_rig`]), builds the robot model and the
//! controller and calls [`app::run`]; it links no simulator and no plotting.
//!
//! * [`cli`]: the process entry (arguments, `--check`, exit codes), also run by `vcc rt`;
//! * [`config`]: the TOML configuration, validated at load with errors naming the field;
//! * [`controller`]: the configured controller (from the one registry of `vcc-core`) and goal;
//! * [`setup`]: the rig, the robot base (`auto` or explicit) and the goal of a configuration,
//!   resolved the same way for vcc-rt and the simulators;
//! * [`cycle`]: one cycle over pre-allocated state (intake, control law, safety, shaping, the
//!   command); [`ports`]: its iceoryx2 ports; [`stats`]: timing histograms; [`status`]: the
//!   published `ControllerStatus` v2; [`target`]: targets set at run time;
//! * [`safety`]: the Waiting -> Servoing -> Holding -> Fault state machine; [`shaping`]: the
//!   velocity, acceleration and torque limits and the ramp to standstill;
//! * [`app`]: the process (real-time set-up, loop and status threads, shutdown, exit codes);
//! * [`os`]: memory locking, CPU affinity, `SCHED_FIFO`, absolute-deadline sleeps on
//!   `CLOCK_MONOTONIC`, stack pre-faulting and a description of the machine;
//! * [`ipc_floor`]: the iceoryx2 calls of one cycle timed call by call (`vcc bench ipc-floor`);
//! * [`bench`](mod@bench): the worst-case timing harness (pre-sized hdrhistogram, cache eviction between
//!   steps, timer overhead), the 1 kHz wake-up jitter loop and a `cyclictest` runner.
//!
//! Linux only. The `unsafe` blocks are libc calls in [`os`], each with its justification.

pub mod app;
pub mod bench;
pub mod cli;
pub mod config;
pub mod controller;
pub mod cycle;
pub mod ipc_floor;
pub mod os;
pub mod ports;
pub mod redundant;
pub mod safety;
pub mod setup;
pub mod shaping;
pub mod stats;
pub mod status;
pub mod target;
