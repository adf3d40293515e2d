"""python `canopen` as the CANopen master of hilbench's emulated CiA 402 drive.

Usage: canopen_master.py EDS GROUP PORT NODE_ID
Prints one JSON object with what it measured; exits 1 on any failure.
"""
import json
import sys
import threading
import time

import canopen

eds, group, port, node_id = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
out = {}

# Our EDS loads in python canopen.
od = canopen.import_od(eds, node_id)
out["eds_objects"] = len(od)
out["eds_tpdo1_cob"] = od[0x1800][1].default

net = canopen.Network()
net.connect(interface="udp_multicast", channel=group, port=port)
try:
    node = canopen.BaseNode402(node_id, eds)
    net.add_node(node)
    # Reset the node and wait for its boot-up (the device answers NMT). The
    # listener is in place before the command: `wait_for_bootup` after the
    # command can miss a boot-up that comes back within microseconds.
    booted = threading.Event()
    net.subscribe(0x700 + node_id, lambda cob, data, ts: data == b"\x00" and booted.set())
    node.nmt.state = "RESET"
    if not booted.wait(5):
        raise SystemExit("no boot-up after NMT reset")
    time.sleep(0.05)
    out["after_reset"] = node.nmt.state

    out["device_type"] = node.sdo.upload(0x1000, 0).hex()
    out["identity"] = [node.sdo[0x1018][s].raw for s in range(1, 5)]
    out["device_name"] = node.sdo[0x1008].raw  # segmented upload
    try:
        node.sdo[0x1000].raw = 1
        out["abort_write_ro"] = None
    except canopen.SdoAbortedError as e:
        out["abort_write_ro"] = e.code
    # A mapping longer than 8 bytes is refused with 0x06040042.
    try:
        node.sdo[0x1A01][0].raw = 0
        for s, m in enumerate([0x606C0020, 0x60640020, 0x60410010], start=1):
            node.sdo[0x1A01][s].raw = m
        node.sdo[0x1A01][0].raw = 3
        out["abort_too_long"] = None
    except canopen.SdoAbortedError as e:
        out["abort_too_long"] = e.code

    # Re-map TPDO1 (statusword + velocity actual) and RPDO1 over SDO, in pre-operational.
    node.nmt.state = "PRE-OPERATIONAL"
    node.tpdo.read()
    node.rpdo.read()
    t1 = node.tpdo[1]
    t1.clear()
    t1.add_variable(0x6041)
    t1.add_variable(0x606C)
    t1.trans_type = 1
    t1.enabled = True
    t2 = node.tpdo[2]
    t2.clear()
    t2.add_variable(0x6061)
    t2.trans_type = 1
    t2.enabled = True
    node.tpdo.save()
    r1 = node.rpdo[1]
    r1.clear()
    r1.add_variable(0x6040)
    r1.add_variable(0x60FF)
    r1.trans_type = 1
    r1.enabled = True
    node.rpdo.save()
    out["tpdo1_map"] = [node.sdo[0x1A00][s].raw for s in range(0, 3)]
    node.sdo[0x6060].raw = 9  # cyclic synchronous velocity

    frames = []
    net.subscribe(0x180 + node_id, lambda cob, data, ts: frames.append(len(data)))
    node.setup_402_state_machine(read_pdos=False)
    node.nmt.state = "OPERATIONAL"
    net.sync.start(0.005)
    r1["Controlword"].raw = 0
    r1["Target velocity"].raw = 0
    r1.start(0.005)
    time.sleep(0.1)
    out["op_mode"] = node.op_mode
    node.state = "OPERATION ENABLED"
    out["state"] = node.state
    target = 5000  # mrad/s
    r1["Target velocity"].raw = target
    time.sleep(0.6)
    out["velocity_tpdo"] = t1["Velocity actual value"].raw
    out["velocity_sdo"] = node.sdo[0x606C].raw
    out["tpdo1_lengths"] = sorted(set(frames))
    out["target"] = target
    node.state = "SWITCH ON DISABLED"
    out["final_state"] = node.state
    r1.stop()
    net.sync.stop()
finally:
    net.disconnect()
print(json.dumps(out))
