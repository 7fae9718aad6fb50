//! # vcc-rt
//!
//! The real-time side of vcc-servo (notes-iceoryx2-and-rt.md §9). The loop process itself is the
//! real-time loop issue's; this crate already holds what the benchmarks need and the loop will
//! reuse:
//!
//! * [`os`]: memory locking, CPU affinity, `SCHED_FIFO`, absolute-deadline sleeps on
//!   `CLOCK_MONOTONIC`, stack pre-faulting and a description of the machine;
//! * [`bench`]: the worst-case timing harness (pre-sized hdrhistogram, cache eviction between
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
