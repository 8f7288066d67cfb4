#!/usr/bin/env python3
"""A third-party MAVLink ground station for the bridge tests: pymavlink.

Listens for the bridge's telemetry on udpin:127.0.0.1:PORT (and writes OUT.ready once it
does) and, depending on the mode, sends commands back to the address the telemetry came
from. Writes what it saw as JSON to --out.

Modes:
  telemetry  record every message for --seconds
  climb      wait for the flight, command a climb of --climb m (MAV_CMD_DO_CHANGE_ALTITUDE),
             an unsupported command, then record until --seconds
  signing    unsigned, wrongly signed and correctly signed change-speed commands (--key)
  fuzz       random datagrams, truncated and corrupted frames to --bridge-port, then one valid
             command
  params     the parameter protocol: the whole list, reads by name and index, sets taken,
             refused and unknown, a setpoint limit that then refuses a climb, a telemetry rate
  mission    the mission protocol: an upload (each item as asked), its download, set current,
             an upload refused for an unsupported item, an unanswered request asked again,
             a clear
  connect    QGroundControl's connect requests in its order (AUTOPILOT_VERSION, AVAILABLE_MODES,
             COMPONENT_METADATA, the mission list), the legacy requests, message intervals, a
             COMMAND_INT and a command id no dialect knows, each sent once and timed to its
             answer; then records until --seconds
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
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_GET_MESSAGE_INTERVAL = 510
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
# No dialect defines it: the bridge must still acknowledge it.
UNKNOWN_COMMAND = 45000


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


class NoVehicle(Exception):
    """The vehicle was not heard, or not flying."""


def vehicle(m, seen, t0, timeout=20, flying_ms=None):
    """The vehicle's first heartbeat (raises NoVehicle without one within `timeout` s);
    with `flying_ms`, once its positions are that far into the flight too (within 20 s).
    Returns the heartbeat and that position (or None)."""
    hb = wait_type(m, "HEARTBEAT", timeout, seen, t0)
    if hb is None:
        raise NoVehicle("no heartbeat")
    if flying_ms is None:
        return hb, None
    gp = wait_type(m, "GLOBAL_POSITION_INT", 20, seen, t0, lambda g: g.time_boot_ms >= flying_ms)
    if gp is None:
        raise NoVehicle("no position")
    return hb, gp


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
    hb, _ = vehicle(m, seen, t0, timeout=10)
    drain(m, args.seconds, seen, t0)
    return {"system_id": hb.get_srcSystem(), "component_id": hb.get_srcComponent()}


def climb(args, m, seen, t0):
    _, gp = vehicle(m, seen, t0, flying_ms=1000)
    system = gp.get_srcSystem()
    target = gp.alt / 1000.0 + args.climb
    command_long(m, system, MAV_CMD_DO_CHANGE_ALTITUDE, [target, 0.0])
    command_long(m, system, MAV_CMD_NAV_LOITER_UNLIM, [])
    drain(m, args.seconds, seen, t0)
    return {"commanded_at_ms": gp.time_boot_ms, "target_m": target, "acks": acks(seen)}


def signing(args, m, seen, t0):
    hb, _ = vehicle(m, seen, t0)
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
    hb, _ = vehicle(m, seen, t0)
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
    # The request and mission protocols with random contents: random command ids (known or
    # not; the seeded sequence holds no setpoint command) with random parameters (NaN and
    # infinities among them), as COMMAND_LONG and COMMAND_INT, and mission requests of random
    # types. Each command must be acknowledged.
    specials = [float("nan"), float("inf"), -float("inf"), -1.0, 0.0, 1e30, 24.0, 148.0, 242.0, 30.0]
    commands = 0
    first = len(seen)
    for k in range(300):
        command = rng.choice([512, 511, 510, 520, 410, rng.randint(0, 65535)])
        params = [rng.choice(specials) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6) for _ in range(7)]
        if k % 3 == 0:
            m.mav.command_int_send(system, 1, 0, command, 0, 0, *params[:4], rng.randint(-2**31, 2**31 - 1),
                                   rng.randint(-2**31, 2**31 - 1), params[6])
        else:
            m.mav.command_long_send(system, 1, command, 0, *params)
        commands += 1
        if k % 10 == 0:
            m.mav.mission_request_list_send(system, 1, rng.randint(0, 255))
        drain(m, 0.002, seen, t0)
    drain(m, 1.0, seen, t0)
    protocol_acks = sum(1 for d in seen[first:] if d["mavpackettype"] == "COMMAND_ACK")
    # The parameter and mission protocols with random contents: unknown and known names
    # with random values, item requests and items out of any upload, random counts, random
    # current items. Answered or dropped; the bridge goes on.
    names = [b"ADAPT_GAMMA", b"FS_TIMEOUT", b"SR_ATTITUDE", b"SR_HEARTBEAT", b"SP_ALT_MIN", b"NO_SUCH", b"", b"\xff\xfe"]
    for k in range(200):
        value = rng.choice(specials) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6)
        choice = k % 6
        if choice == 0:
            m.mav.param_set_send(system, 1, rng.choice(names), value, rng.randint(1, 10))
        elif choice == 1:
            m.mav.param_request_read_send(system, 1, rng.choice(names), rng.randint(-2, 40))
        elif choice == 2:
            m.mav.mission_count_send(system, 1, rng.randint(0, 65535), rng.randint(0, 3))
        elif choice == 3:
            m.mav.mission_item_int_send(system, 1, rng.randint(0, 300), rng.randint(0, 20), rng.choice([16, 17, 18, 20, 178, 186, 45000 % 65536]),
                                        0, 1, value, value, value, value, rng.randint(-2**31, 2**31 - 1),
                                        rng.randint(-2**31, 2**31 - 1), value, 0)
        elif choice == 4:
            m.mav.mission_request_int_send(system, 1, rng.randint(0, 65535), 0)
        else:
            m.mav.mission_set_current_send(system, 1, rng.randint(0, 65535))
        drain(m, 0.002, seen, t0)
    m.mav.mission_clear_all_send(system, 1, 0)
    drain(m, 0.5, seen, t0)
    # Still serving: a valid command is acknowledged.
    command_long(m, system, MAV_CMD_DO_CHANGE_SPEED, [0.0, 243.0])
    ack = wait_type(m, "COMMAND_ACK", 5, seen, t0)
    drain(m, 1.5, seen, t0)
    return {
        "sent": sent,
        "commands": commands,
        "protocol_acks": protocol_acks,
        "ack_after": None if ack is None else ack.result,
    }


def exchange(m, send, answered, timeout, seen, t0):
    """Calls send() once and waits up to `timeout` s until answered(messages so far) holds;
    returns the seconds it took, or None."""
    start = time.monotonic()
    first = len(seen)
    send()
    while time.monotonic() - start < timeout:
        msg = m.recv_match(blocking=True, timeout=0.02)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        seen.append(record(msg, t0))
        if answered(seen[first:]):
            return time.monotonic() - start
    return None


def request(m, system, command, params, reply, seen, t0, timeout=1.0):
    """A command sent once: its acknowledgement's result and delay, and (when `reply` names a
    message) the delay of that message after it."""
    out = {"command": command, "result": None, "ack_s": None, "reply": reply, "reply_s": None}

    def acked(new):
        for d in new:
            if d["mavpackettype"] == "COMMAND_ACK" and d["command"] == command and out["result"] is None:
                out["result"] = d["result"]
                out["ack_target"] = [d.get("target_system"), d.get("target_component")]
        return out["result"] is not None and (reply is None or any(d["mavpackettype"] == reply for d in new))

    out["ack_s"] = exchange(m, lambda: command_long(m, system, command, params), acked, timeout, seen, t0)
    if reply is not None:
        got = [d for d in seen if d["mavpackettype"] == reply]
        out["reply_s"] = out["ack_s"]
        out["reply_message"] = got[-1] if got else None
    return out


def connect_sequence(args, m, seen, t0):
    # Once the flight is under way (positions arrive).
    hb, _ = vehicle(m, seen, t0, flying_ms=500)
    system = hb.get_srcSystem()
    steps = {}
    # QGroundControl's order on connect.
    steps["autopilot_version"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [148], "AUTOPILOT_VERSION", seen, t0)
    steps["available_modes"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [435], None, seen, t0)
    steps["component_metadata"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [397], None, seen, t0)
    count = {}

    def mission_count(new):
        for d in new:
            if d["mavpackettype"] == "MISSION_COUNT":
                count.update(d)
        return bool(count)

    seconds = exchange(m, lambda: m.mav.mission_request_list_send(system, 1, 0), mission_count, 1.5, seen, t0)
    if count:
        m.mav.mission_ack_send(system, 1, 0, 0)
    steps["mission_list"] = {"seconds": seconds, "count": count.get("count"), "mission_type": count.get("mission_type")}
    # The other requests ground stations make.
    steps["home_position"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [242], "HOME_POSITION", seen, t0)
    steps["get_home_position"] = request(m, system, MAV_CMD_GET_HOME_POSITION, [], "HOME_POSITION", seen, t0)
    steps["capabilities"] = request(
        m, system, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1], "AUTOPILOT_VERSION", seen, t0
    )
    steps["gps_raw_int"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [24], "GPS_RAW_INT", seen, t0)
    steps["extended_sys_state"] = request(m, system, MAV_CMD_REQUEST_MESSAGE, [245], "EXTENDED_SYS_STATE", seen, t0)
    steps["unknown_command"] = request(m, system, UNKNOWN_COMMAND, [], None, seen, t0)
    steps["set_interval"] = request(m, system, MAV_CMD_SET_MESSAGE_INTERVAL, [30, 100000], None, seen, t0)
    steps["too_fast"] = request(m, system, MAV_CMD_SET_MESSAGE_INTERVAL, [30, 10], None, seen, t0)
    steps["get_interval"] = request(m, system, MAV_CMD_GET_MESSAGE_INTERVAL, [30], "MESSAGE_INTERVAL", seen, t0)
    # COMMAND_INT: a change of speed to the speed in force.
    vfr = wait_type(m, "VFR_HUD", 5, seen, t0)
    speed = vfr.airspeed if vfr is not None else 240.0
    result = {}

    def int_acked(new):
        for d in new:
            if d["mavpackettype"] == "COMMAND_ACK" and d["command"] == MAV_CMD_DO_CHANGE_SPEED:
                result["result"] = d["result"]
        return bool(result)

    seconds = exchange(
        m,
        lambda: m.mav.command_int_send(system, 1, 0, MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0, speed, 0, 0, 0, 0, 0),
        int_acked,
        1.0,
        seen,
        t0,
    )
    steps["command_int"] = {"seconds": seconds, "result": result.get("result")}
    interval_set_at = time.monotonic() - t0
    drain(m, args.seconds, seen, t0)
    return {"steps": steps, "interval_set_at": interval_set_at}


def param_values(new):
    return [d for d in new if d["mavpackettype"] == "PARAM_VALUE"]


def parameters(args, m, seen, t0):
    hb, gp = vehicle(m, seen, t0, flying_ms=1000)
    system = hb.get_srcSystem()
    out = {}
    listed = {}

    def complete(new):
        for d in param_values(new):
            listed[d["param_index"]] = d
        counts = {d["param_count"] for d in listed.values()}
        return len(counts) == 1 and len(listed) == counts.pop()

    out["list_s"] = exchange(m, lambda: m.mav.param_request_list_send(system, 1), complete, 5.0, seen, t0)
    out["list"] = [listed[k] for k in sorted(listed)]

    def one(send, kind="PARAM_VALUE"):
        got = []

        def answered(new):
            got.extend(d for d in new if d["mavpackettype"] == kind)
            return bool(got)

        seconds = exchange(m, send, answered, 1.0, seen, t0)
        return {"seconds": seconds, "reply": got[0] if got else None}

    out["read_name"] = one(lambda: m.mav.param_request_read_send(system, 1, b"ADAPT_GAMMA", -1))
    out["read_index"] = one(lambda: m.mav.param_request_read_send(system, 1, b"", 14))
    out["read_unknown"] = one(lambda: m.mav.param_request_read_send(system, 1, b"NO_SUCH", -1), "PARAM_ERROR")
    sets = {}
    for key, name, value in [
        ("gamma", b"ADAPT_GAMMA", 0.5),
        ("gamma_refused", b"ADAPT_GAMMA", -1.0),
        ("fs_timeout", b"FS_TIMEOUT", 0.05),
        ("attitude_rate", b"SR_ATTITUDE", 5.0),
        ("altitude_max", b"SP_ALT_MAX", gp.alt / 1000.0 + 50.0),
    ]:
        sets[key] = one(lambda: m.mav.param_set_send(system, 1, name, value, 9))
        sets[key]["wall"] = time.monotonic() - t0
    sets["unknown"] = one(lambda: m.mav.param_set_send(system, 1, b"NO_SUCH", 1.0, 9), "PARAM_ERROR")
    out["sets"] = sets
    # Above the new altitude limit: a climb is refused.
    command_long(m, system, MAV_CMD_DO_CHANGE_ALTITUDE, [gp.alt / 1000.0 + 100.0, 0.0])
    # The law: CTRL_LAW 1 starts a baseline controller, which takes over (told in STATUSTEXT).
    start = time.monotonic()
    sets["law"] = one(lambda: m.mav.param_set_send(system, 1, b"CTRL_LAW", 1.0, 1))
    took = wait_type(m, "STATUSTEXT", 10, seen, t0, lambda s: "(baseline) holds authority" in s.text)
    out["law_change_s"] = None if took is None else time.monotonic() - start
    out["law_change_text"] = None if took is None else took.text
    drain(m, args.seconds, seen, t0)
    out["acks"] = acks(seen)
    return out


def mission_protocol(args, m, seen, t0):
    hb, _ = vehicle(m, seen, t0, flying_ms=500)
    system = hb.get_srcSystem()
    out = {}
    home = (37.9402, -75.4664)
    items = [
        # Far north (the aircraft flies toward it), then an unlimited loiter.
        (16, 0, [0, 0, 0, 0], int((home[0] + 0.5) * 1e7), int(home[1] * 1e7), 9144.0),
        (17, 0, [0, 0, 3000, 0], int((home[0] + 0.6) * 1e7), int(home[1] * 1e7), 9144.0),
    ]

    def send_item(seq, item):
        command, frame, p, x, y, z = item
        m.mav.mission_item_int_send(system, 1, seq, frame, command, 0, 1, *p, x, y, z, 0)

    def upload(items, answer=True):
        log = []
        read = [0]

        def step(new):
            # exchange() passes every message since the count: each is handled once.
            fresh, read[0] = new[read[0]:], len(new)
            for d in fresh:
                kind = d["mavpackettype"]
                if kind == "MISSION_REQUEST_INT":
                    log.append(("request", d["seq"]))
                    if answer and d["seq"] < len(items):
                        send_item(d["seq"], items[d["seq"]])
                elif kind == "MISSION_ACK":
                    log.append(("ack", d["type"]))
                    return True
            return False

        seconds = exchange(m, lambda: m.mav.mission_count_send(system, 1, len(items), 0), step,
                           1.5 if answer else 4.0, seen, t0)
        return {"seconds": seconds, "log": log}

    out["upload"] = upload(items)
    current = wait_type(m, "MISSION_CURRENT", 3, seen, t0)
    out["current_after_upload"] = None if current is None else current.to_dict()
    # Download.
    got = {}
    read = [0]

    def download(new):
        fresh, read[0] = new[read[0]:], len(new)
        for d in fresh:
            if d["mavpackettype"] == "MISSION_COUNT":
                got["count"] = d["count"]
                for seq in range(d["count"]):
                    m.mav.mission_request_int_send(system, 1, seq, 0)
            elif d["mavpackettype"] == "MISSION_ITEM_INT":
                got.setdefault("items", {})[d["seq"]] = d
        return "count" in got and len(got.get("items", {})) == got["count"]

    out["download_s"] = exchange(m, lambda: m.mav.mission_request_list_send(system, 1, 0), download, 1.5, seen, t0)
    m.mav.mission_ack_send(system, 1, 0, 0)
    out["download"] = [got.get("items", {}).get(k) for k in range(got.get("count", 0))]
    # Set current.
    current = {}

    def became(new):
        for d in new:
            if d["mavpackettype"] == "MISSION_CURRENT" and d["seq"] == 1:
                current.update(d)
        return bool(current)

    out["set_current_s"] = exchange(m, lambda: m.mav.mission_set_current_send(system, 1, 1), became, 1.5, seen, t0)
    # An unsupported item (MAV_CMD_NAV_RETURN_TO_LAUNCH) ends its upload with the reason.
    out["refused"] = upload([items[0], (20, 0, [0, 0, 0, 0], 0, 0, 0.0)])
    # An item not sent: the request is repeated.
    out["unanswered"] = upload(items[:1], answer=False)
    # What the vehicle holds now, then a clear.
    count = {}
    exchange(m, lambda: m.mav.mission_request_list_send(system, 1, 0),
             lambda new: any(d["mavpackettype"] == "MISSION_COUNT" and not count.update(d) for d in new), 1.5, seen, t0)
    out["count_after"] = count.get("count")
    acked = {}
    exchange(m, lambda: m.mav.mission_clear_all_send(system, 1, 0),
             lambda new: any(d["mavpackettype"] == "MISSION_ACK" and not acked.update(d) for d in new), 1.5, seen, t0)
    out["clear_ack"] = acked.get("type")
    drain(m, args.seconds, seen, t0)
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=["telemetry", "climb", "signing", "fuzz", "connect", "params", "mission"])
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--climb", type=float, default=100.0)
    p.add_argument("--key", default="")
    p.add_argument("--bridge-port", type=int, default=0, help="fuzz: the bridge's UDP port")
    args = p.parse_args()
    m = connect(args.port)
    # Listening: the test starts the processes once this file exists.
    with open(args.out + ".ready", "w") as f:
        f.write("listening\n")
    t0 = time.monotonic()
    seen = []
    modes = {
        "telemetry": telemetry,
        "climb": climb,
        "signing": signing,
        "fuzz": fuzz,
        "connect": connect_sequence,
        "params": parameters,
        "mission": mission_protocol,
    }
    try:
        result = modes[args.mode](args, m, seen, t0)
    except NoVehicle as e:
        result = {"error": str(e)}
    result["messages"] = seen
    with open(args.out, "w") as f:
        json.dump(result, f)
    return 0 if "error" not in result else 1


if __name__ == "__main__":
    sys.exit(main())
