"""MAVLink 2 signing against the reference implementation: pymavlink as a ground station
talks to uam-fake-autopilot (uam's signing code) with the same key, and counts what verifies.

    uam-fake-autopilot --bridge-config signed.toml --duration 8 &
    MAVLINK20=1 python3 bridge/examples/pymavlink_signing.py KEY_FILE [udpout:127.0.0.1:24540]

(`signed.toml`: bridge/examples/loopback.toml with a `[signing]` table whose key_file is
KEY_FILE; docs/BRIDGE.md, "MAVLink 2 signing". pymavlink speaks MAVLink 1, which cannot be
signed, unless MAVLINK20=1.) It prints how many of the fake's signed frames pymavlink verified
(good / bad / unsigned), how many of its own signed commands the fake acknowledged, and how many
of the same commands unsigned it acknowledged (must be 0).
"""

import os
import sys
import time

from pymavlink import mavutil


def main():
    if os.environ.get("MAVLINK20") != "1":
        sys.exit("set MAVLINK20=1 (MAVLink 1 frames cannot be signed)")
    key = bytes.fromhex(open(sys.argv[1]).read().strip())
    url = sys.argv[2] if len(sys.argv) > 2 else "udpout:127.0.0.1:24540"
    m = mavutil.mavlink_connection(url, source_system=1, source_component=191)
    m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=3)
    acks = heartbeats = 0
    t0 = time.time()
    while time.time() - t0 < 3:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                             mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                31, 20000, 0, 0, 0, 0, 0)
        end = time.time() + 0.2
        while time.time() < end:
            msg = m.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            acks += msg.get_type() == "COMMAND_ACK"
            heartbeats += msg.get_type() == "HEARTBEAT"
    s = m.mav.signing
    print(f"signed: {heartbeats} HEARTBEAT and {acks} COMMAND_ACK received; signatures good "
          f"{s.goodsig_count}, bad {s.badsig_count}, unsigned {s.unsigned_count}")
    u = mavutil.mavlink_connection(url, source_system=1, source_component=192)
    unsigned_acks = 0
    end = time.time() + 1.0
    while time.time() < end:
        u.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                31, 20000, 0, 0, 0, 0, 0)
        unsigned_acks += u.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1) is not None
    print(f"unsigned: {unsigned_acks} COMMAND_ACK received (must be 0)")
    sys.exit(0 if s.badsig_count == 0 and s.goodsig_count > 0 and acks > 0
             and unsigned_acks == 0 else 1)


if __name__ == "__main__":
    main()
