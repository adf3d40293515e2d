"""python `canopen` as the outside master of `bench run robot-canopen --side emulators`.

The bench serves only the robot's devices (CiA 402 drives, nodes 1 and 2,
plus the DBC pose sensor); this script is the whole master: NMT, SDO, the
PDO set-up read from the nodes, SYNC, RPDOs, and the CiA 402 power-up.

Usage: canopen_outside_master.py EDS GROUP PORT
Prints one JSON object with what it measured; exits 1 on any failure.
"""
import json
import sys
import threading
import time

import canopen

eds, group, port = sys.argv[1], sys.argv[2], int(sys.argv[3])
DRIVE, STEER = 1, 2
out = {}

net = canopen.Network()
net.connect(interface="udp_multicast", channel=group, port=port)
try:
    nodes = {}
    booted = {}
    for nid in (DRIVE, STEER):
        n = canopen.BaseNode402(nid, eds)
        net.add_node(n)
        nodes[nid] = n
        ev = threading.Event()
        booted[nid] = ev
        net.subscribe(0x700 + nid, lambda cob, data, ts, ev=ev: data == b"\x00" and ev.set())
    # The bench side may still be starting: retry reset communication until
    # both boot-ups are heard.
    deadline = time.time() + 10
    while not all(e.is_set() for e in booted.values()):
        if time.time() > deadline:
            raise SystemExit("no boot-up from nodes %s" % [n for n, e in booted.items() if not e.is_set()])
        net.nmt.send_command(0x82)  # reset communication, all nodes
        time.sleep(0.3)
    time.sleep(0.05)
    out["after_reset"] = {nid: nodes[nid].nmt.state for nid in nodes}
    for nid, n in nodes.items():
        out["device_type_%d" % nid] = n.sdo.upload(0x1000, 0).hex()
        out["identity_%d" % nid] = [n.sdo[0x1018][s].raw for s in range(1, 5)]

    # PDOs as the nodes have them (read over SDO), SYNC-driven.
    for n in nodes.values():
        n.tpdo.read()
        n.rpdo.read()
        n.sdo[0x6060].raw = 9  # cyclic synchronous velocity
        n.setup_402_state_machine(read_pdos=False)
    for n in nodes.values():
        n.nmt.state = "OPERATIONAL"
    net.sync.start(0.005)
    for n in nodes.values():
        r1 = n.rpdo[1]
        r1["Controlword"].raw = 0
        r1["Target velocity"].raw = 0
        r1.start(0.005)
    time.sleep(0.1)
    out["nmt"] = {nid: nodes[nid].nmt.state for nid in nodes}
    for nid, n in nodes.items():
        out["op_mode_%d" % nid] = n.op_mode
        n.state = "OPERATION ENABLED"
        out["state_%d" % nid] = n.state
    target = 3000  # mrad/s on the drive wheel
    nodes[DRIVE].rpdo[1]["Target velocity"].raw = target
    time.sleep(0.8)
    out["target"] = target
    out["velocity_tpdo"] = nodes[DRIVE].tpdo[2]["Velocity actual value"].raw
    out["velocity_sdo"] = nodes[DRIVE].sdo[0x606C].raw
    out["steer_velocity_sdo"] = nodes[STEER].sdo[0x606C].raw
    # Still enabled after a while on our SYNCs: nothing on the bench side tripped.
    out["state_after"] = {nid: nodes[nid].state for nid in nodes}
    for n in nodes.values():
        n.state = "SWITCH ON DISABLED"
    out["final_state"] = {nid: nodes[nid].state for nid in nodes}
    for n in nodes.values():
        n.rpdo[1].stop()
    net.sync.stop()
finally:
    net.disconnect()
print(json.dumps(out))
