#!/usr/bin/env bash
# The project's test command (README "Tests"): formatting, lints, the whole test suite and the
# no_std build of vcc-core for a Cortex-M4F target. Needs only the pinned toolchain
# (rust-toolchain.toml); run `.ci/run` on a fresh machine to install its components first.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, warnings denied)"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== cargo test"
# Includes vcc-tunnel (tunnel/): its loopback test runs the chain through two tunnel ends and
# uses the `vcc` binary this same build makes for the root package's tests.
cargo test --workspace --locked
echo "== cargo bench --no-run (the benchmarks build; CI times nothing, tests/cli_bench.rs smoke-runs the harness)"
cargo bench --workspace --no-run --locked
echo "== no_std build of vcc-core for thumbv7em-none-eabihf"
cargo build -p vcc-core --target thumbv7em-none-eabihf --release --locked
echo "== all checks passed"
