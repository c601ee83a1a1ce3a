"""Checks of the Python client against a running `zenarm up` (endpoint as argv[1]).

Run by `clients/cli/tests/cli.rs` in CI; by hand: python3 clients/python/tests/test_client.py tcp/127.0.0.1:7447
"""

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from zenarm_client import Client, ZenarmError  # noqa: E402


def expect_error(code, f, *args, **kw):
    try:
        f(*args, **kw)
    except ZenarmError as e:
        assert e.code == code, f"expected {code}, got {e.code}: {e}"
        return e
    raise AssertionError(f"expected the error {code}")


def main(ep):
    with Client(ep) as a, Client(ep) as b:
        s = a.state()
        assert s["v"] == 2 and "group" in s["state"], s
        # Commands need control; the refusal says so.
        expect_error("no-lease", a.home)
        a.acquire("python-a")
        e = expect_error("not-holder", b.acquire, "python-b")
        assert "controlled by python-a" in e.message, e.message
        expect_error("not-holder", b.power, True)
        # A stranger who copies the holder's lease id still cannot sign for it.
        b._lease, b._secret = a._lease, b"\x00" * 16
        expect_error("bad-signature", b.power, True)
        b._lease = None
        # The kinematics node: FK of the thesis's zero pose, IK back to the same joints.
        fk = a.fk([0.0] * 6)
        p = fk["flange"]["position_m"]
        assert max(abs(x - y) for x, y in zip(p, (0.0, 0.049, 0.941))) < 1e-9, p
        q = [0.1, 0.5, 1.4, 0.2, 0.7, -0.3]
        pose = a.fk(q)["flange"]
        ik = a.ik(pose["position_m"], pose["quaternion_wxyz"], current=q)
        assert ik["status"]["kind"] == "exact", ik
        assert len(ik["solutions"]) == 8, len(ik["solutions"])
        chosen = ik["solutions"][ik["chosen"]]["joints"]
        assert max(abs(x - y) for x, y in zip(chosen, q)) < 1e-9, chosen
        # Power, home, a joint move, a program check with a positioned problem.
        if a.state()["state"]["group"] == "disabled":
            a.power(True)
            a.wait(lambda s: s["group"] == "standby", 5, "power on")
        else:
            expect_error("refused", a.power, True)  # already powered: said so, nothing changes
        a.home()
        a.wait(lambda s: s["homed"] and s["group"] == "standby", 10, "homing")
        target = [0.2, 0.5, 1.5, 0.0, 0.8, 0.0]
        a.move_joint(target, 0.8)
        a.wait(lambda s: s["group"] == "moving", 2, "moving")
        # Standby comes when the reference arrives; the axes then settle onto it.
        a.wait(lambda s: s["group"] == "standby", 15, "the move")
        s = a.wait(lambda s: max(abs(x - y) for x, y in zip(s["joints"], target)) < 1e-3, 5, "the axes on the target")
        assert s["group"] == "standby" and not s["latched"], s
        e = expect_error("check-failed", a.run_program, "G92 X350 Y0 Z350\nG01 X600 F6000\n", check_only=True)
        assert "line 2" in e.message, e.message
        r = a.run_program("G92 X350 Y0 Z350\nG101 X0 Y0 Z0\n", check_only=True)
        assert r["ok"] and r["segments"] == 1, r
        # A NaN never leaves as a number: the controller refuses the malformed request.
        expect_error("malformed", a.move_joint, [math.nan] * 6)
    print("python client: ok")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447")
