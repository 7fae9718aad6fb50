#!/usr/bin/env python3
"""Example feature producer: publishes StereoFeatures on ``<domain>/camera/stereo_features``
the way a perception process (OpenCV marker detection) would.

The content is a deterministic function of ``seq`` (:func:`make_sample`), so a consumer can
check every sample exactly; ``tests/ipc_python.rs`` does (its ``expected_features`` is the
same formula). A real producer fills ``left``/``right`` from its detector instead.

    python3 feature_producer.py --domain vcc --count 300 --rate 100

Needs ``iceoryx2==0.9.3`` (``ipc_bridge/python/setup_venv.sh`` makes a virtual environment).
Exits 0 after ``--count`` samples or on SIGINT/SIGTERM.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcc_msgs  # noqa: E402

# Capture-to-publish latency written into every sample, ns.
LATENCY_NS = 5_000_000


def make_sample(seq: int, t_publish_ns: int) -> vcc_msgs.StereoFeatures:
    """The deterministic content of sample ``seq`` (exactly representable binary fractions).

    n_points = 4 + seq % 5; every third sample has point ``seq % n_points`` invalid (zeroed);
    left[i] = (100 + 10 i + (seq % 64) / 32, 50 + 20 i + (seq % 7) / 2),
    right[i] = (left_u + 30.25, left_v - 1.5); frame_id = seq + 1000.
    """
    s = vcc_msgs.StereoFeatures()
    s.t_capture_ns = t_publish_ns - LATENCY_NS
    s.t_publish_ns = t_publish_ns
    s.seq = seq
    s.frame_id = seq + 1000
    n = 4 + seq % 5
    s.n_points = n
    mask = (1 << n) - 1
    if seq % 3 == 0:
        mask &= ~(1 << (seq % n))
    s.valid_mask = mask
    for i in range(n):
        if mask & (1 << i):
            u = 100 + 10 * i + (seq % 64) / 32
            v = 50 + 20 * i + (seq % 7) / 2
            s.left[i][0] = u
            s.left[i][1] = v
            s.right[i][0] = u + 30.25
            s.right[i][1] = v - 1.5
    return s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default=vcc_msgs.DEFAULT_DOMAIN)
    ap.add_argument("--count", type=int, default=300, help="samples to publish (0 = forever)")
    ap.add_argument("--rate", type=float, default=100.0, help="samples per second")
    ap.add_argument("--first-seq", type=int, default=1)
    ap.add_argument("--node-name", default="vcc-py-feature-producer")
    args = ap.parse_args()

    iox2 = vcc_msgs.load_iceoryx2()
    stop = vcc_msgs.stop_on_signals()
    node = vcc_msgs.create_node(iox2, args.domain, args.node_name)
    service = vcc_msgs.open_service(iox2, node, args.domain, "stereo_features")
    publisher = vcc_msgs.create_publisher(iox2, service, "stereo_features")

    period_ns = int(1e9 / args.rate)
    next_ns = vcc_msgs.monotonic_ns()
    sent = 0
    seq = args.first_seq
    while not stop["now"] and (args.count == 0 or sent < args.count):
        now = vcc_msgs.monotonic_ns()
        if now < next_ns:
            time.sleep((next_ns - now) / 1e9)
            continue
        next_ns += period_ns
        sample = make_sample(seq, vcc_msgs.monotonic_ns())
        uninit = publisher.loan_uninit()
        publisher_sample = uninit.write_payload(sample)
        publisher_sample.send()
        sent += 1
        seq += 1
    print(f"published {sent} samples on {vcc_msgs.service_name(args.domain, 'stereo_features')}")
    sys.stdout.flush()
    publisher.delete()
    del service
    del node
    return 0


if __name__ == "__main__":
    sys.exit(main())
