#!/usr/bin/env python3
"""Prints one line per criterion benchmark found under target/criterion (or the directory given):
median with its 95 % interval, mean, and the slowest sample (time per iteration of the slowest of
the 100 samples), in ns. This is how docs/results/bench/criterion-medians.txt is made:

    taskset -c 1 cargo bench --bench core -- --warm-up-time 1 --measurement-time 3
    cargo bench --bench ipc -- --warm-up-time 1 --measurement-time 3
    python3 scripts/criterion-medians.py > docs/results/bench/criterion-medians.txt
"""
import json
import pathlib
import sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/criterion")
rows = []
for est in sorted(root.glob("**/new/estimates.json")):
    d = est.parent
    bench = json.loads((d / "benchmark.json").read_text())
    e = json.loads(est.read_text())
    s = json.loads((d / "sample.json").read_text())
    slowest = max(t / n for t, n in zip(s["times"], s["iters"]))
    m = e["median"]
    rows.append((bench["full_id"], m["point_estimate"], m["confidence_interval"]["lower_bound"],
                 m["confidence_interval"]["upper_bound"], e["mean"]["point_estimate"], slowest))
if not rows:
    sys.exit(f"no criterion results under {root}: run cargo bench first")
w = max(len(r[0]) for r in rows)
for name, med, lo, hi, mean, slow in rows:
    print(f"{name:<{w}}  median {med:9.1f}  CI [{lo:9.1f}, {hi:9.1f}]  mean {mean:9.1f}"
          f"  slowest-sample {slow:9.1f}")
