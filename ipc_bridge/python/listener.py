#!/usr/bin/env python3
"""Example subscriber: prints every sample of one vcc service as a JSON line, the way a Python
robot driver (``joint_command``), dashboard (``controller_status``) or recorder would consume it.

    python3 listener.py --domain vcc --service joint_command [--count N] [--timeout S]

One JSON object per sample on standard output, field names as in ``vcc_msgs.py`` (and the C
header), arrays as lists, integers exact, floats with ``repr`` precision (they round-trip
exactly), NaN and infinities as ``null``. A line ``{"ready": true}`` is printed once the
subscriber exists, so a caller knows when publishing can start (``joint_command`` keeps no
history: samples sent before a subscriber exists are not delivered to it). ``tests/ipc_python.rs`` runs this against a Rust publisher and
compares every field.

Needs ``iceoryx2==0.9.3`` (``ipc_bridge/python/setup_venv.sh`` makes a virtual environment).
Exits 0 after ``--count`` samples, 3 on ``--timeout`` without a new sample, 0 on SIGINT/SIGTERM.
"""

import argparse
import ctypes
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcc_msgs  # noqa: E402


def to_plain(value):
    """A ctypes value as JSON-ready Python: structures as dicts, arrays as lists."""
    if isinstance(value, ctypes.Structure):
        return {name: to_plain(getattr(value, name)) for name, _ in value._fields_}
    if isinstance(value, ctypes.Array):
        return [to_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None  # NaN (a value that does not exist, e.g. in ControllerStatus) or infinity
    return value


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default=vcc_msgs.DEFAULT_DOMAIN)
    ap.add_argument("--service", default="joint_command", choices=sorted(vcc_msgs.SERVICES))
    ap.add_argument("--count", type=int, default=0, help="samples to print (0 = until stopped)")
    ap.add_argument("--timeout", type=float, default=0.0,
                    help="exit 3 after this many seconds without a sample (0 = never)")
    ap.add_argument("--node-name", default="vcc-py-listener")
    args = ap.parse_args()

    iox2 = vcc_msgs.load_iceoryx2()
    stop = vcc_msgs.stop_on_signals()
    node = vcc_msgs.create_node(iox2, args.domain, args.node_name)
    service = vcc_msgs.open_service(iox2, node, args.domain, args.service)
    subscriber = vcc_msgs.create_subscriber(service)
    print(json.dumps({"ready": True}), flush=True)

    received = 0
    last = time.monotonic()
    code = 0
    while not stop["now"] and (args.count == 0 or received < args.count):
        sample = subscriber.receive()
        if sample is None:
            if args.timeout > 0 and time.monotonic() - last > args.timeout:
                print(f"listener: no sample for {args.timeout} s", file=sys.stderr)
                code = 3
                break
            time.sleep(0.0005)
            continue
        plain = to_plain(sample.payload().contents)
        sample.delete()
        print(json.dumps(plain), flush=True)
        received += 1
        last = time.monotonic()
    subscriber.delete()
    del service
    del node
    return code


if __name__ == "__main__":
    sys.exit(main())
