//! `vcc-rt`: the real-time visual-servo loop process. Everything is in [`vcc_rt::cli`]; this
//! binary links the loop, the IPC bridge, the rig reader and `vcc-core`, and no simulator.

fn main() -> std::process::ExitCode {
    vcc_rt::cli::main()
}
