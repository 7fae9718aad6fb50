//! The wire contract is the same in Rust, C, C++ and Python: every struct size, alignment and
//! field offset, every constant, service name and QoS value (`vcc_ipc::msgs::layout`).
//!
//! C and C++: `tests/c/layout.c` is compiled against `include/vcc_msgs.h` with the system
//! compiler (`cc` as C11, `c++` as C++17; the compilers the Rust toolchain links with) and run.
//! Python: `python/vcc_msgs.py --layout` with the system `python3` (standard library only).

use std::path::{Path, PathBuf};
use std::process::Command;

const CRATE: &str = env!("CARGO_MANIFEST_DIR");

fn rust_lines() -> Vec<String> {
    vcc_ipc::msgs::layout::describe()
}

fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

fn compare(what: &str, got: &str) {
    let want = rust_lines();
    let got: Vec<&str> = got.lines().collect();
    for (i, w) in want.iter().enumerate() {
        assert_eq!(
            got.get(i).copied(),
            Some(w.as_str()),
            "{what}, line {}",
            i + 1
        );
    }
    assert_eq!(
        got.len(),
        want.len(),
        "{what}: extra lines {:?}",
        &got[want.len()..]
    );
}

fn out_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcc-ipc-layout");
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn compile_and_run(compiler: &str, args: &[&str], exe: &Path) -> String {
    run(Command::new(compiler)
        .args(args)
        .arg(format!("-I{CRATE}/include"))
        .arg(format!("{CRATE}/tests/c/layout.c"))
        .arg("-o")
        .arg(exe));
    run(&mut Command::new(exe))
}

#[test]
fn c_header_matches_rust() {
    let exe = out_dir().join("layout_c");
    let text = compile_and_run("cc", &["-std=c11", "-Wall", "-Wextra", "-Werror"], &exe);
    compare("C (vcc_msgs.h)", &text);
}

#[test]
fn cxx_header_matches_rust() {
    let exe = out_dir().join("layout_cxx");
    let text = compile_and_run(
        "c++",
        &["-std=c++17", "-Wall", "-Wextra", "-Werror", "-x", "c++"],
        &exe,
    );
    compare("C++ (vcc_msgs.h)", &text);
}

#[test]
fn python_classes_match_rust() {
    let text = run(Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(format!("{CRATE}/python/vcc_msgs.py"))
        .arg("--layout"));
    compare("Python (vcc_msgs.py)", &text);
}

#[test]
fn the_contract_covers_every_message_and_service() {
    let lines = rust_lines();
    for k in vcc_ipc::ServiceKind::ALL {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(&format!("qos {} ", k.key()))),
            "{k}"
        );
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("struct ") && l.contains(k.type_name())),
            "{k}"
        );
    }
}
