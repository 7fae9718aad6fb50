#!/usr/bin/env bash
# Regenerates the instruction-count tables in the rustdoc of the step functions
# (`vcc_core::servo::Law::step` for the kinematic laws, `vcc_core::control::Controller::step` for
# the sliding-mode controller): for every controller of `vcc bench list`, the instructions of one
# step under valgrind's callgrind, collected only inside `vcc_rt::bench::counted_step` over N
# untimed steps of the `vcc bench worst-case` inputs (docs/callgrind.md, recipe 2).
#
# Instructions, not cycles: the count depends only on the binary and the inputs, not on the load
# of the machine (the time per step is `vcc bench worst-case`'s).
#
# Usage: bash scripts/step-counts.sh [N]          (default 2000 steps; needs valgrind)
#        bash scripts/step-counts.sh --check [N]  (fails if a table would change)
#        LAWS='classical vcc_tri_log smc' bash scripts/step-counts.sh   (a subset)
#        NO_BUILD=1 ...                          (use the release binary as built)
set -euo pipefail
cd "$(dirname "$0")/.."
check=0
if [ "${1:-}" = "--check" ]; then check=1; shift; fi
n=${1:-2000}
command -v valgrind >/dev/null || { echo "valgrind is not installed (apt-get install valgrind)" >&2; exit 1; }
[ -n "${NO_BUILD:-}" ] || cargo build --release --bin vcc >&2
vcc=${CARGO_TARGET_DIR:-target}/release/vcc
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
: > "$tmp/counts"
for law in ${LAWS:-$($vcc bench list)}; do
    ir=$(valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.out" --toggle-collect='*counted_step*' \
        "$vcc" bench count --law "$law" --steps "$n" 2>&1 >/dev/null |
        sed -n 's/.*Collected : \([0-9]*\).*/\1/p')
    echo "$law $(( ir / n ))" >> "$tmp/counts"
    echo "$law: $(( ir / n )) instructions per step" >&2
done
python3 - "$tmp/counts" "$check" "$n" \
    "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- core rt_loop src || echo '+changes')" \
    "$(rustc --version | cut -d' ' -f1-2)" "$(valgrind --version)" <<'PY'
import sys
counts_file, check, n, commit, rustc, valgrind = sys.argv[1:]
counts = dict(l.split() for l in open(counts_file) if l.strip())
def table(names, what):
    rows = [f"/// | `{k}` | {int(counts[k]):,} |" for k in names if k in counts]
    return ([f"/// | {what} | instructions per step |", "/// |---|---|"] + rows +
            ["///", f"/// Measured by `bash scripts/step-counts.sh`: {n} steps of the `vcc bench "
             "worst-case` inputs", f"/// under callgrind, commit {commit}, {rustc}, {valgrind}."])
kinematic = [k for k in counts if not k.startswith("smc")]
smc = [k for k in counts if k.startswith("smc")]
changed = False
for path, names, what in [("core/src/servo.rs", kinematic, "law"),
                          ("core/src/control/registry.rs", smc, "controller")]:
    text = open(path).read().split("\n")
    begin = next(i for i, l in enumerate(text) if "<!-- step-counts:begin -->" in l)
    end = next(i for i, l in enumerate(text) if "<!-- step-counts:end -->" in l)
    indent = text[begin][: text[begin].index("///")]
    new = text[: begin + 1] + [indent + l for l in table(names, what)] + text[end:]
    old_rows = [l.strip() for l in text[begin:end] if l.strip().startswith("/// | `")]
    new_rows = [l for l in table(names, what) if l.startswith("/// | `")]
    if old_rows != new_rows:
        changed = True
    if check == "0":
        open(path, "w").write("\n".join(new))
        print(f"updated {path}")
if check == "1" and changed:
    sys.exit("the step-count tables are out of date: run bash scripts/step-counts.sh")
PY
