"""The thesis's circle test (Appendix A.1) as a Python client of `zenarm up`.

Takes control, powers on and homes if needed, T1, moves to the circle's start by a
linear move, streams 600 flange poses at 20 ms on a 50 mm circle (the controller solves
them on its kinematics node), stops, and prints the radius error measured from the
controller's own joint states through the kinematics node's FK.

    python3 clients/python/examples/circle.py [--connect tcp/127.0.0.1:7447] [--json]
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from zenarm_client import Client, ZenarmError  # noqa: E402

CENTRE = (0.374, 0.049, 0.320)  # m, as in `zenarm demo circle`
RADIUS = 0.050
POINTS = 600
PERIOD = 0.020
DOWN = (0.0, 0.0, 1.0, 0.0)  # w x y z: the flange pointing down (180° about y)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with Client(args.connect) as c:
        first = c.state()
        c.acquire(f"python-circle {os.getpid()}")
        s = first["state"]
        if s.get("latched"):
            raise ZenarmError("latched", f"the robot has a latched stop ({s['latched']}): reset it first")
        if s["group"] == "disabled":
            c.power(True)
            c.wait(lambda s: s["group"] == "standby", 5, "standby after power-on")
        if not s["homed"]:
            c.home()
            c.wait(lambda s: s["homed"] and s["group"] == "standby", 10, "homing")
        c.mode("t1")
        start = (CENTRE[0] + RADIUS, CENTRE[1], CENTRE[2])
        c.move_linear(start, DOWN, speed_mm_s=150.0)
        # Until the flange is there at rest: a second run starts where the first ended, and
        # its approach is then too short for any state to show it moving.
        c.wait(lambda s: s["group"] == "standby" and math.dist(s["tcp_m"], start) < 0.5e-3, 15, "the approach")
        samples = []
        t0 = time.monotonic()
        for k in range(POINTS + 1):
            a = 2.0 * math.pi * k / POINTS
            # The last pose ends the stream: the controller holds it, back in standby.
            c.stream_pose((CENTRE[0] + RADIUS * math.cos(a), CENTRE[1] + RADIUS * math.sin(a), CENTRE[2]), DOWN,
                          last=k == POINTS)
            samples.append(c.state()["state"]["joints"])
            time.sleep(max(0.0, t0 + (k + 1) * PERIOD - time.monotonic()))
        end = c.wait(lambda s: s["group"] in ("standby", "error-stop"), 3, "the end of the stream")
        if end.get("latched"):
            raise ZenarmError("stopped", f"the circle stopped: {end['latched']}")
        # The radius error of what the robot did, from its joints through the node's FK.
        errors = []
        for q in samples[POINTS // 10:]:  # after the first tenth (the stream's start)
            p = c.fk(q)["flange"]["position_m"]
            r = math.hypot(p[0] - CENTRE[0], p[1] - CENTRE[1])
            errors.append(max(abs(r - RADIUS), abs(p[2] - CENTRE[2])) * 1e3)
        result = {"points": POINTS, "radius_error_max_mm": max(errors),
                  "radius_error_mean_mm": sum(errors) / len(errors), "duration_s": time.monotonic() - t0}
        if args.json:
            print(json.dumps(result))
        else:
            print(f"circle of {POINTS} poses at {PERIOD * 1e3:.0f} ms: radius error max "
                  f"{result['radius_error_max_mm']:.3f} mm, mean {result['radius_error_mean_mm']:.3f} mm")


if __name__ == "__main__":
    try:
        main()
    except ZenarmError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
