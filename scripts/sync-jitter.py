#!/usr/bin/env python3
"""SYNC period jitter on the UDP host bus, as a CANopen device sees it.

Usage: sync-jitter.py GROUP PORT SECONDS
Listens with python-can `udp_multicast` for SYNC (COB-ID 0x080) and prints the
period statistics in µs as JSON. python-can stamps on reception in Python
(python-can #1881: ±900 µs against candump's ±5 µs), so this is an upper bound
on the jitter the bench produces.
"""
import json
import sys
import time

import can
import numpy as np

group, port, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
bus = can.Bus(interface="udp_multicast", channel=group, port=port)
stamps = []
end = time.monotonic() + seconds
while time.monotonic() < end:
    m = bus.recv(0.1)
    if m is not None and m.arbitration_id == 0x080 and not m.is_extended_id:
        stamps.append(time.monotonic())
bus.shutdown()
p = np.diff(np.array(stamps)) * 1e6
if len(p) < 2:
    print(json.dumps({"syncs": len(stamps)}))
    sys.exit(1)
dev = np.abs(p - np.median(p))
print(json.dumps({
    "syncs": len(stamps),
    "period_median_us": round(float(np.median(p)), 1),
    "period_p1_us": round(float(np.percentile(p, 1)), 1),
    "period_p99_us": round(float(np.percentile(p, 99)), 1),
    "jitter_p99_us": round(float(np.percentile(dev, 99)), 1),
    "jitter_max_us": round(float(dev.max()), 1),
}))
