#!/usr/bin/env python3
"""MAVProxy, headless, driven through pexpect, as a ground station for the bridge tests.

Starts MAVProxy (`python3 -m MAVProxy.mavproxy --master udpin:127.0.0.1:PORT`) (writing
OUT.ready once it runs) in the directory of --out and waits for the vehicle and its
parameters. Then, without --mission, runs `param show`, sets the adaptive law's Γ with
`param set` and reads it back; with --mission FILE, loads the waypoints with `wp load FILE`
and waits until the last one is current and the flight has ended. Afterwards it counts the messages of MAVProxy's
telemetry log (mav.tlog) by type. Writes what it saw as JSON to --out.
"""
import argparse
import json
import os
import re
import sys
import time

import pexpect

def run(args):
    out = {}
    workdir = os.path.dirname(os.path.abspath(args.out))
    command = [
        "-m", "MAVProxy.mavproxy",
        "--master", f"udpin:127.0.0.1:{args.port}",
        "--source-system", "250",
        "--default-modules", "param,cmdlong,log,wp",
        "--state-basedir", workdir,
        "--nowait",
    ]
    child = pexpect.spawn(sys.executable, command, cwd=workdir, encoding="utf-8", timeout=30, env=dict(os.environ, TERM="dumb"))
    transcript = open(os.path.join(workdir, "mavproxy.txt"), "w")
    child.logfile_read = transcript
    with open(args.out + ".ready", "w") as f:
        f.write("listening\n")
    t0 = time.monotonic()
    try:
        child.expect(r"Received (\d+) parameters", timeout=40)
        out["received"] = int(child.match.group(1))
        out["parameters_s"] = time.monotonic() - t0
        if args.mission:
            return fly_mission(child, args, out, t0)
        child.sendline("param show *")
        # The listing, until MAVProxy has been quiet for a second.
        child.expect(r"ADAPT_\w+\s+\S+")
        shown = child.after
        while child.expect([r"\n", pexpect.TIMEOUT], timeout=1.0) == 0:
            shown += child.before + "\n"
        out["shown"] = sorted(set(re.findall(r"^\s*([A-Z][A-Z0-9_]+)\s+-?[0-9.]+", shown, re.M)))
        child.sendline("param set ADAPT_GAMMA 0.6")
        time.sleep(1.0)
        child.sendline("param show ADAPT_GAMMA")
        child.expect(r"ADAPT_GAMMA\s+([-0-9.e]+)")
        out["gamma_after"] = float(child.match.group(1))
        out["done_s"] = time.monotonic() - t0
    except (pexpect.TIMEOUT, pexpect.EOF) as e:
        out["error"] = f"{type(e).__name__} waiting for MAVProxy; its output is in mavproxy.txt"
    finally:
        child.sendline("exit")
        child.close(force=True)
        transcript.close()
        out["tlog"] = count_tlog(os.path.join(workdir, "mav.tlog"))
    return out


def fly_mission(child, args, out, t0):
    child.sendline(f"wp load {args.mission}")
    child.expect(r"Sent all (\d+) waypoints", timeout=20)
    out["sent"] = int(child.match.group(1))
    out["loaded_s"] = time.monotonic() - t0
    last = out["sent"] - 1
    # MISSION_CURRENT reports each new current item ("waypoint N").
    child.expect(rf"waypoint {last}\b", timeout=args.timeout)
    out["last_current_s"] = time.monotonic() - t0
    # The flight's end: the plant stops, the heartbeat drops its armed flag.
    child.expect(r"DISARMED", timeout=args.timeout)
    out["disarmed_s"] = time.monotonic() - t0
    return out


def count_tlog(path):
    """Messages of a MAVProxy telemetry log, by type."""
    from pymavlink import mavutil

    counts = {}
    if not os.path.exists(path):
        return counts
    log = mavutil.mavlink_connection(path)
    while True:
        m = log.recv_match()
        if m is None:
            break
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return counts


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--mission", help="a waypoint file (QGC WPL 110) to load with `wp load`")
    p.add_argument("--timeout", type=float, default=240.0, help="how long the mission may take, s")
    args = p.parse_args()
    result = run(args)
    with open(args.out, "w") as f:
        json.dump(result, f)
    return 0 if "error" not in result else 1


if __name__ == "__main__":
    sys.exit(main())
