"""A python `canopen` LocalNode (an outside CANopen device) on the UDP host bus.

Usage: canopen_local_node.py EDS GROUP PORT NODE_ID SECONDS
Serves SDO from our EDS, answers NMT, sends a 50 ms heartbeat; at the end
prints the NMT state and the objects the master wrote, as JSON.
"""
import json
import sys
import time

import canopen

eds, group, port, node_id, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
net = canopen.Network()
net.connect(interface="udp_multicast", channel=group, port=port)
written = []
try:
    node = canopen.LocalNode(node_id, eds)
    net.add_node(node)
    node.add_write_callback(lambda index, subindex, od, data: written.append([index, subindex, data.hex()]))
    node.nmt.state = "PRE-OPERATIONAL"
    node.nmt.send_command(0)  # boot-up
    node.nmt.start_heartbeat(50)
    print("ready", flush=True)
    time.sleep(seconds)
    state = node.nmt.state
    node.nmt.stop_heartbeat()
finally:
    net.disconnect()
print(json.dumps({"state": state, "written": written}))
