//! vcc-servo's library: what the `vcc` command line runs that is more than argument handling.
//!
//! - [`demo`]: the orchestration of `vcc demo` (three processes over iceoryx2, the convergence
//!   watch, the summary, the plot).

pub mod demo;
