#!/usr/bin/env bash
# Instructions per controller step under valgrind's callgrind (docs/callgrind.md): a figure that
# does not depend on machine noise. For every law, `vcc bench count` runs N1 and N2 untimed steps
# over the same pre-generated inputs; (Ir(N2) - Ir(N1)) / (N2 - N1) removes the set-up cost. A
# second run with --toggle-collect='*counted_step*' collects only inside the step (a cross-check
# that does not count the loop).
#
# Usage: bash scripts/callgrind.sh [N1 [N2]]   (defaults 1000 and 3000; needs valgrind)
#        LAWS='classical vcc_tri_log' bash scripts/callgrind.sh   (a subset; default: `vcc bench list`)
set -euo pipefail
cd "$(dirname "$0")/.."
n1=${1:-1000}
n2=${2:-3000}
command -v valgrind >/dev/null || { echo "valgrind is not installed (apt-get install valgrind)" >&2; exit 1; }
cargo build --release --bin vcc >&2
vcc=target/release/vcc
laws=${LAWS:-$($vcc bench list)}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
collected() { # law steps [extra valgrind args...]
    local law=$1 steps=$2
    shift 2
    valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.out" "$@" \
        "$vcc" bench count --law "$law" --steps "$steps" 2>&1 >/dev/null |
        sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
echo "valgrind: $(valgrind --version); binary: $vcc ($(rustc --version))"
echo
echo "| law | Ir, N = $n1 | Ir, N = $n2 | instructions per step (difference) | per step (toggle-collect) |"
echo "|---|---|---|---|---|"
for law in $laws; do
    a=$(collected "$law" "$n1")
    b=$(collected "$law" "$n2")
    t=$(collected "$law" "$n2" --toggle-collect='*counted_step*')
    per=$(( (b - a) / (n2 - n1) ))
    pert=$(( t / n2 ))
    echo "| \`$law\` | $a | $b | $per | $pert |"
done
