#!/usr/bin/env bash
# The project's test command (README "Tests"): formatting, lints, the whole test suite and the
# no_std build of vcc-core for a Cortex-M4F target. Needs only the pinned toolchain
# (rust-toolchain.toml); run `.ci/run` on a fresh machine to install its components first.
set -euo pipefail
cd "$(dirname "$0")/.."
# vcc-tunnel (tunnel/) is a workspace of its own (tunnel/Cargo.toml says why); it shares this
# workspace's target directory, so crates both build with the same features are built once.
TUNNEL=(--manifest-path tunnel/Cargo.toml)
TUNNEL_TARGET="${CARGO_TARGET_DIR:-$PWD/target}"
echo "== cargo fmt --check"
cargo fmt --all -- --check
cargo fmt "${TUNNEL[@]}" -- --check
echo "== cargo clippy (all targets, warnings denied)"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== cargo clippy: vcc-tunnel"
CARGO_TARGET_DIR="$TUNNEL_TARGET" cargo clippy "${TUNNEL[@]}" --all-targets --locked -- -D warnings
echo "== cargo test"
cargo test --workspace --locked
echo "== cargo test: vcc-tunnel"
# Its loopback test runs the chain through two tunnel ends with the `vcc` binary the command
# above built (target/debug/vcc).
CARGO_TARGET_DIR="$TUNNEL_TARGET" cargo test "${TUNNEL[@]}" --locked
echo "== cargo bench --no-run (the benchmarks build; CI times nothing, tests/cli_bench.rs smoke-runs the harness)"
cargo bench --workspace --no-run --locked
echo "== no_std build of vcc-core for thumbv7em-none-eabihf"
cargo build -p vcc-core --target thumbv7em-none-eabihf --release --locked
echo "== all checks passed"
