"""A Python client of the zenarm controller over Zenoh (eclipse-zenoh 1.x).

Everything here is the wire of docs/protocol.md, spoken with eclipse-zenoh and the
standard library: read the state, take control (a lease kept by a heartbeat thread),
command the robot, ask the kinematics node, and stream set-points. Every message sent
under the lease is signed with its secret (HMAC-SHA256 of the key, a zero byte and the
payload, in the zenoh attachment) and carries a fresh `seq`.

    from zenarm_client import Client
    with Client("tcp/127.0.0.1:7447") as c:
        print(c.state()["state"]["group"])
        c.acquire("me")
        c.power(True); c.wait(lambda s: s["group"] == "standby", 5, "power on")
        c.home();      c.wait(lambda s: s["homed"] and s["group"] == "standby", 10, "homing")

The session never scouts by multicast and listens nowhere: it connects to the endpoint
it is given (loopback by default).
"""

import hashlib
import hmac
import json
import threading
import time

import zenoh

VERSION = 2


class ZenarmError(Exception):
    """A refusal from the controller or the kinematics node, or no answer."""

    def __init__(self, code, message):
        super().__init__(f"{message} ({code})")
        self.code = code
        self.message = message


def _encoding(name):
    return zenoh.Encoding(f"application/json;zenarm.{name}.v{VERSION}")


class Client:
    """One zenoh session to a zenarm controller (robot `robot`, default `rx60`)."""

    def __init__(self, connect="tcp/127.0.0.1:7447", robot="rx60"):
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("peer"))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
        self.robot = robot
        self.session = zenoh.open(conf)
        self._cond = threading.Condition()
        self._state = None
        self._lease = None
        self._secret = None
        self._client = None
        self._beat = None
        self._stop_beat = threading.Event()
        self._seq = 0
        self._seq_lock = threading.Lock()
        self._sub = self.session.declare_subscriber(f"zenarm/{robot}/state", self._on_state)

    # ---- plumbing ----------------------------------------------------------------------

    def _on_state(self, sample):
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self._cond:
            # Callbacks may run on several threads: keep the newest by the controller's clock.
            old = self._state
            if old is None or msg.get("state", {}).get("time_ns", 0) >= old.get("state", {}).get("time_ns", 0):
                self._state = msg
                self._cond.notify_all()

    def _next_seq(self):
        with self._seq_lock:
            self._seq += 1
            return self._seq

    def _sign(self, key, payload):
        """The attachment of a message of the lease: HMAC-SHA256(secret, key ‖ 0 ‖ payload)."""
        return hmac.new(self._secret, key.encode() + b"\0" + payload, hashlib.sha256).hexdigest().encode()

    def _signed(self, message):
        """`message` with the lease id and a fresh `seq` (to be sent signed)."""
        m = {"v": VERSION, "lease": self._lease, "seq": self._next_seq()}
        m.update(message)
        return m

    def _ask(self, key, message, name, timeout=3.0, signed=False):
        payload = json.dumps(message).encode()
        extra = {"attachment": self._sign(key, payload)} if signed else {}
        replies = self.session.get(key, payload=payload, encoding=_encoding(name), timeout=timeout, **extra)
        for reply in replies:
            sample = reply.ok
            if sample is None:
                raise ZenarmError("error-reply", f"an error reply on {key}")
            return json.loads(sample.payload.to_bytes())
        raise ZenarmError("no-answer", f"nobody answered on {key}: is `zenarm up` running?")

    def close(self):
        """Gives control back (if held) and closes the session."""
        if self._lease is not None:
            try:
                self.release()
            except ZenarmError:
                pass
        self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *_):
        self.close()

    # ---- state -------------------------------------------------------------------------

    def state(self, timeout=5.0):
        """The newest `StateMsg` (a dict), waiting up to `timeout` s for the first."""
        end = time.monotonic() + timeout
        with self._cond:
            while self._state is None:
                left = end - time.monotonic()
                if left <= 0:
                    raise ZenarmError("no-state", f"no state on zenarm/{self.robot}/state: is `zenarm up` running?")
                self._cond.wait(left)
            return self._state

    def wait(self, predicate, timeout, what, fresh=True):
        """Waits until `predicate(state)` holds for the `state` part of a StateMsg.

        With `fresh` (the default) only states the controller took at least 40 ms after the
        newest one seen at the call count: after a command, a state still on its way from
        before it must not satisfy the wait.
        """
        end = time.monotonic() + timeout
        with self._cond:
            t0 = self._state["state"].get("time_ns", 0) + 40_000_000 if (fresh and self._state) else -1
            while True:
                s = self._state["state"] if self._state else None
                if s is not None and s.get("time_ns", 0) > t0 and predicate(s):
                    return s
                left = end - time.monotonic()
                if left <= 0:
                    raise ZenarmError("timeout", f"{what}: not reached in {timeout} s (state: {s})")
                self._cond.wait(left)

    # ---- control -----------------------------------------------------------------------

    def acquire(self, client="python", ttl_ms=1000.0):
        """Takes the control lease as `client` and keeps it with a heartbeat thread."""
        r = self._ask(f"zenarm/{self.robot}/cmd/lease",
                      {"v": VERSION, "action": "acquire", "client": client, "ttl_ms": ttl_ms}, "LeaseRequest")
        if "lease" not in r:
            raise ZenarmError(r.get("code"), r.get("message"))
        self._lease, self._secret, self._client = r["lease"], bytes.fromhex(r["secret"]), client
        self._stop_beat.clear()

        def beat():
            while not self._stop_beat.wait(ttl_ms / 4000.0):
                try:
                    self._ask(f"zenarm/{self.robot}/cmd/lease",
                              self._signed({"action": "heartbeat", "ttl_ms": ttl_ms}), "LeaseRequest", signed=True)
                except ZenarmError:
                    pass

        self._beat = threading.Thread(target=beat, daemon=True)
        self._beat.start()
        return self._lease

    def release(self):
        """Gives the control lease back."""
        self._stop_beat.set()
        if self._beat is not None:
            self._beat.join()
        msg = self._signed({"action": "release"})
        self._ask(f"zenarm/{self.robot}/cmd/lease", msg, "LeaseRequest", signed=True)
        self._lease = None

    def command(self, verb, **fields):
        """`cmd/<verb>` under the lease, signed; returns the reply, raises ZenarmError on a
        refusal. `stop` needs no lease: without one it goes unsigned."""
        if self._lease is None:
            # Without control only `stop` is accepted; the others are refused (`no-lease`).
            r = self._ask(f"zenarm/{self.robot}/cmd/{verb}", dict(fields, v=VERSION), "CommandRequest")
        else:
            r = self._ask(f"zenarm/{self.robot}/cmd/{verb}", self._signed(fields), "CommandRequest", signed=True)
        if not r.get("ok"):
            raise ZenarmError(r.get("code"), r.get("message"))
        return r

    def power(self, on):
        return self.command("power", on=bool(on))

    def home(self):
        return self.command("home")

    def mode(self, mode):
        return self.command("mode", mode=mode)

    def reset(self):
        return self.command("reset")

    def stop(self):
        return self.command("stop")

    def move_joint(self, joints_rad, speed_fraction=0.5):
        return self.command("move_joint", target=list(joints_rad), speed_fraction=speed_fraction)

    def move_linear(self, position_m, quaternion_wxyz, speed_mm_s=100.0):
        pose = {"position_m": list(position_m), "quaternion_wxyz": list(quaternion_wxyz)}
        return self.command("move_linear", pose=pose, speed_mm_s=speed_mm_s)

    def run_program(self, text, name="program", check_only=False):
        """`cmd/program`: returns the ProgramReply; raises ZenarmError with its problems."""
        fields = {"name": name, "text": text, "check_only": check_only}
        if self._lease is None:
            r = self._ask(f"zenarm/{self.robot}/cmd/program", dict(fields, v=VERSION), "ProgramRequest", timeout=60.0)
        else:
            r = self._ask(f"zenarm/{self.robot}/cmd/program", self._signed(fields), "ProgramRequest", timeout=60.0,
                          signed=True)
        if not r.get("ok"):
            problems = "; ".join(f"line {p['line']}: {p['message']}" for p in r.get("problems", []))
            raise ZenarmError(r.get("code"), f"{r.get('message')} {problems}".strip())
        return r

    # ---- kinematics --------------------------------------------------------------------

    def fk(self, joints_rad, solver="analytic"):
        """Forward kinematics on the kinematics node: the FkReply."""
        return self._ask(f"zenarm/{self.robot}/kin/{solver}/fk", {"v": VERSION, "joints": list(joints_rad)},
                         "FkRequest")

    def ik(self, position_m, quaternion_wxyz, current=None, solver="analytic"):
        """Inverse kinematics on the kinematics node: the IkReply (all solutions, the chosen one)."""
        msg = {"v": VERSION, "pose": {"position_m": list(position_m), "quaternion_wxyz": list(quaternion_wxyz)}}
        if current is not None:
            msg["current"] = list(current)
        return self._ask(f"zenarm/{self.robot}/kin/{solver}/ik", msg, "IkRequest")

    # ---- streams -----------------------------------------------------------------------

    def _publish(self, stream, message, name):
        key = f"zenarm/{self.robot}/{stream}"
        payload = json.dumps(self._signed(message)).encode()
        self.session.put(key, payload, encoding=_encoding(name), attachment=self._sign(key, payload))

    def stream_pose(self, position_m, quaternion_wxyz, last=False):
        """One flange pose of a Cartesian stream (solved by the controller's kinematics node);
        `last=True` ends the stream on it: held in standby, without a stop."""
        pose = {"position_m": list(position_m), "quaternion_wxyz": list(quaternion_wxyz)}
        msg = {"pose": pose}
        if last:
            msg["end"] = True
        self._publish("stream/pose", msg, "PoseSetpointMsg")

    def stream_joints(self, joints_rad, last=False):
        """One set-point of a joint stream; `last=True` ends the stream on it: held in
        standby, without a stop."""
        msg = {"joints": list(joints_rad)}
        if last:
            msg["end"] = True
        self._publish("stream/joints", msg, "JointSetpointMsg")

    # ---- the simulated safety I/O ---------------------------------------------------------

    def sim_io(self, **inputs):
        """Changes the simulated safety I/O (`io/sim`: estop_pressed, enabling,
        light_curtain_clear, door_closed); returns the inputs it now publishes."""
        return self._ask(f"zenarm/{self.robot}/io/sim", dict(inputs, v=VERSION), "SimIoRequest")
