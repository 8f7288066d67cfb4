#!/usr/bin/env python3
"""A third-party MAVLink ground station for the bridge tests: pymavlink.

Listens for the bridge's telemetry on udpin:127.0.0.1:PORT and, depending on the mode, sends
commands back to the address the telemetry came from. Writes what it saw as JSON to --out.

Modes:
  telemetry  record every message for --seconds
  climb      wait for the flight, command a climb of --climb m (MAV_CMD_DO_CHANGE_ALTITUDE),
             an unsupported command, then record until --seconds
  signing    unsigned, wrongly signed and correctly signed change-speed commands (--key)
  fuzz       random datagrams, truncated and corrupted frames to --bridge-port, then one valid
             command
"""
import argparse
import json
import os
import random
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

MAV_CMD_DO_CHANGE_ALTITUDE = 186
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_NAV_LOITER_UNLIM = 17


def connect(port):
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    return m


def record(msg, t0):
    d = msg.to_dict()
    d["_wall"] = time.monotonic() - t0
    return d


def wait_type(m, kind, timeout, seen, t0, condition=lambda msg: True):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        seen.append(record(msg, t0))
        if msg.get_type() == kind and condition(msg):
            return msg
    return None


def drain(m, seconds, seen, t0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is not None and msg.get_type() != "BAD_DATA":
            seen.append(record(msg, t0))


def command_long(m, system, command, params):
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(system, 1, command, 0, *p)


def acks(seen):
    return [(d["command"], d["result"]) for d in seen if d["mavpackettype"] == "COMMAND_ACK"]


def telemetry(args, m, seen, t0):
    hb = wait_type(m, "HEARTBEAT", 10, seen, t0)
    if hb is None:
        return {"error": "no heartbeat"}
    drain(m, args.seconds, seen, t0)
    return {"system_id": hb.get_srcSystem(), "component_id": hb.get_srcComponent()}


def climb(args, m, seen, t0):
    gp = wait_type(m, "GLOBAL_POSITION_INT", 20, seen, t0, lambda g: g.time_boot_ms >= 1000)
    if gp is None:
        return {"error": "no position"}
    system = gp.get_srcSystem()
    target = gp.alt / 1000.0 + args.climb
    command_long(m, system, MAV_CMD_DO_CHANGE_ALTITUDE, [target, 0.0])
    command_long(m, system, MAV_CMD_NAV_LOITER_UNLIM, [])
    drain(m, args.seconds, seen, t0)
    return {"commanded_at_ms": gp.time_boot_ms, "target_m": target, "acks": acks(seen)}


def signing(args, m, seen, t0):
    hb = wait_type(m, "HEARTBEAT", 20, seen, t0)
    if hb is None:
        return {"error": "no heartbeat"}
    system = hb.get_srcSystem()
    out = {}
    # Unsigned: must be refused, no acknowledgement.
    command_long(m, system, MAV_CMD_DO_CHANGE_SPEED, [0.0, 240.0])
    drain(m, 1.5, seen, t0)
    out["unsigned_acks"] = acks(seen)
    # Signed with another key: refused.
    m.setup_signing(bytes(32 * [7]), sign_outgoing=True, allow_unsigned_callback=lambda *a: True)
    command_long(m, system, MAV_CMD_DO_CHANGE_SPEED, [0.0, 241.0])
    drain(m, 1.5, seen, t0)
    out["wrong_key_acks"] = acks(seen)
    # Signed with the bridge's key: accepted.
    m.setup_signing(bytes.fromhex(args.key), sign_outgoing=True, allow_unsigned_callback=lambda *a: False)
    command_long(m, system, MAV_CMD_DO_CHANGE_SPEED, [0.0, 242.0])
    wait_type(m, "COMMAND_ACK", 5, seen, t0)
    out["signed_acks"] = acks(seen)
    drain(m, 0.5, seen, t0)
    out["signed_messages_after_key"] = sum(1 for d in seen[-50:] if d["mavpackettype"] == "ATTITUDE")
    return out


def fuzz(args, m, seen, t0):
    hb = wait_type(m, "HEARTBEAT", 20, seen, t0)
    if hb is None:
        return {"error": "no heartbeat"}
    system = hb.get_srcSystem()
    bridge = ("127.0.0.1", args.bridge_port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(20101)
    # A valid COMMAND_LONG frame to cut and corrupt.
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    frame = mav.command_long_encode(system, 1, MAV_CMD_DO_CHANGE_SPEED, 0, 0, 240, 0, 0, 0, 0, 0).pack(mav)
    sent = {"random": 0, "truncated": 0, "corrupted": 0}
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        for _ in range(50):
            n = rng.randint(1, 300)
            sock.sendto(bytes(rng.getrandbits(8) for _ in range(n)), bridge)
            sent["random"] += 1
            sock.sendto(frame[: rng.randint(1, len(frame) - 1)], bridge)
            sent["truncated"] += 1
            bad = bytearray(frame)
            bad[rng.randint(10, len(bad) - 3)] ^= 1 << rng.randint(0, 7)
            sock.sendto(bytes(bad), bridge)
            sent["corrupted"] += 1
        drain(m, 0.01, seen, t0)
    # Still serving: a valid command is acknowledged.
    command_long(m, system, MAV_CMD_DO_CHANGE_SPEED, [0.0, 243.0])
    ack = wait_type(m, "COMMAND_ACK", 5, seen, t0)
    drain(m, 1.5, seen, t0)
    return {"sent": sent, "ack_after": None if ack is None else ack.result}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=["telemetry", "climb", "signing", "fuzz"])
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--climb", type=float, default=100.0)
    p.add_argument("--key", default="")
    p.add_argument("--bridge-port", type=int, default=0, help="fuzz: the bridge's UDP port")
    args = p.parse_args()
    m = connect(args.port)
    t0 = time.monotonic()
    seen = []
    result = {"telemetry": telemetry, "climb": climb, "signing": signing, "fuzz": fuzz}[args.mode](args, m, seen, t0)
    result["messages"] = seen
    with open(args.out, "w") as f:
        json.dump(result, f)
    return 0 if "error" not in result else 1


if __name__ == "__main__":
    sys.exit(main())
