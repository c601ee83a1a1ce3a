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
import math
import struct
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


# ---- the binary batch layout (docs/protocol.md, "Binary batches") ------------------------

BATCH_REQUEST_BINARY = f"application/octet-stream;zenarm.IkBatchRequest.v{VERSION}"
BATCH_REPLY_BINARY = f"application/octet-stream;zenarm.IkBatchReply.v{VERSION}"
MAX_MESSAGE_BYTES = 4 * 1024 * 1024  # a batch and its reply
MAX_BATCH = 10_000
MAX_JOINTS = 16
MAX_NAME_BYTES = 64
MAX_ITEM_MESSAGE_BYTES = 1024
_FRAMES = {"flange": 1, "tcp": 2}
_OPTIONS = ("frame", "keep_configuration", "nearest_reachable", "position_tolerance_m",
            "orientation_tolerance_rad", "time_budget_ms", "seed", "weights")
_KINDS = ("exact", "approximate", "unreachable", "no-admissible", "invalid-input")
_REASONS = ("joint-limits", "configuration")


def _pose_parts(pose):
    """(position_m, quaternion_wxyz) as lists, of a pair or of a Pose dict."""
    position, quaternion = (pose["position_m"], pose["quaternion_wxyz"]) if isinstance(pose, dict) else pose
    position, quaternion = list(position), list(quaternion)
    if len(position) != 3 or len(quaternion) != 4:
        raise ZenarmError("malformed", f"a pose has {len(position)} coordinates and {len(quaternion)} "
                                       "quaternion components, not 3 and 4")
    return position, quaternion


def encode_ik_batch_request(poses, seed, chain=False, options=None):
    """An `IkBatchRequest` in the fixed little-endian layout: bytes.

    `poses`: (position_m [x, y, z], quaternion_wxyz [w, x, y, z]) pairs (or Pose dicts);
    `seed`: the joints the batch starts from (None: none given, k = 0); `options`: a dict
    of the IK options. Only what the layout cannot hold is refused here (ZenarmError: an
    unknown option, a count past its byte); the node judges the values and the bounds
    (a non-unit quaternion, 10 001 poses), so that a client can be shown its refusals.
    """
    options = dict(options or {})
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise ZenarmError("malformed", f"options: unknown field {unknown[0]!r}")
    seed = [] if seed is None else list(seed)
    if len(seed) > 0xFF or len(poses) > 0xFFFF_FFFF:
        raise ZenarmError("too-large", f"{len(seed)} seed joints, {len(poses)} poses: past the layout's counts")
    frame = options.get("frame")
    if frame is not None and frame not in _FRAMES:
        raise ZenarmError("invalid-value", f"options.frame: {frame!r} is neither 'flange' nor 'tcp'")
    flags = (bool(options.get("keep_configuration")) << 0) | (bool(options.get("nearest_reachable")) << 1)
    tail = []
    try:
        weights = options.get("weights")
        if weights is not None:
            weights = list(weights)
            if len(weights) > 0xFF:
                raise ZenarmError("too-large", f"options.weights: {len(weights)} weights, past the layout's u8")
            flags |= 1 << 6
            tail.append(struct.pack(f"<B{len(weights)}d", len(weights), *weights))
        for bit, name in ((2, "position_tolerance_m"), (3, "orientation_tolerance_rad"), (4, "time_budget_ms")):
            if options.get(name) is not None:
                flags |= 1 << bit
                tail.append(struct.pack("<d", options[name]))
        if options.get("seed") is not None:
            flags |= 1 << 5
            tail.append(struct.pack("<Q", options["seed"]))
        head = struct.pack(f"<4sIIBBBB{len(seed)}d", b"ZBQ1", VERSION, len(poses), 1 if chain else 0,
                           _FRAMES.get(frame, 0), flags, len(seed), *seed)
        body = bytearray(head + b"".join(tail))
        for pose in poses:
            position, quaternion = _pose_parts(pose)
            body += struct.pack("<7d", *position, *quaternion)
    except struct.error as e:
        raise ZenarmError("invalid-value", f"IkBatchRequest: {e}") from None
    return bytes(body)


class _Reader:
    """Reads a frame front to back; every shortfall is a ZenarmError naming the byte."""

    def __init__(self, data):
        self.data, self.at = data, 0

    def left(self):
        return len(self.data) - self.at

    def take(self, fmt, what):
        size = struct.calcsize(fmt)
        if size > self.left():
            raise ZenarmError("malformed", f"{what} at byte {self.at}: needs {size} bytes, {self.left()} left")
        values = struct.unpack_from(fmt, self.data, self.at)
        self.at += size
        return values if len(values) > 1 else values[0]

    def finite(self, what):
        at, x = self.at, self.take("<d", what)
        if not math.isfinite(x):
            raise ZenarmError("invalid-value", f"{what} at byte {at}: {x} is not a finite number")
        return x

    def text(self, size, what):
        at = self.at
        raw = self.take(f"<{size}s", what)
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ZenarmError("malformed", f"{what} at byte {at}: not UTF-8") from None


def decode_ik_batch_reply(data):
    """An `IkBatchReply` in the fixed little-endian layout → the dict of its JSON form
    (`v`, `solver`, `results` [{"status": {"kind": …, …}, "joints": [...] | None}],
    `partial`, `time_us`).

    Strict as docs/protocol.md says: the size first, the magic, each count against its bound
    (`too-large`) and against the bytes left (`malformed`) before anything is read for it,
    reserved bytes 0, known kinds and reasons, finite numbers, and the frame ending exactly
    where its counts say; any failure raises ZenarmError saying what and at which byte.
    """
    data = bytes(data)
    if len(data) > MAX_MESSAGE_BYTES:
        raise ZenarmError("too-large", f"IkBatchReply: {len(data)} bytes, more than {MAX_MESSAGE_BYTES}")
    r = _Reader(data)
    if r.take("<4s", "magic") != b"ZBR1":
        raise ZenarmError("malformed", f"magic at byte 0: {data[:4]!r}, not b'ZBR1'")
    v = r.take("<I", "v")
    if v != VERSION:
        raise ZenarmError("wrong-version", f"v at byte 4: {v}, not {VERSION}")
    n = r.take("<I", "number of results")
    if n > MAX_BATCH:
        raise ZenarmError("too-large", f"number of results at byte 8: {n}, more than {MAX_BATCH}")
    partial = r.take("<B", "partial")
    if partial > 1:
        raise ZenarmError("malformed", f"partial at byte 12: {partial}, neither 0 nor 1")
    solver_len = r.take("<B", "solver length")
    if solver_len > MAX_NAME_BYTES:
        raise ZenarmError("too-large", f"solver length at byte 13: {solver_len}, more than {MAX_NAME_BYTES}")
    reserved = r.take("<H", "reserved")
    if reserved != 0:
        raise ZenarmError("malformed", f"reserved at byte 14: {reserved}, not 0")
    time_us = r.finite("time_us")
    if solver_len > r.left():
        raise ZenarmError("malformed", f"solver length at byte 13: {solver_len}, {r.left()} bytes left")
    solver = r.text(solver_len, "solver")
    if 2 * n > r.left():  # an item is at least its kind and its joint count
        raise ZenarmError("malformed", f"number of results at byte 8: {n} items need at least {2 * n} bytes, "
                                       f"{r.left()} left")
    results = []
    for i in range(n):
        item = f"results[{i}]"
        at = r.at
        kind = r.take("<B", f"{item}.status.kind")
        if kind >= len(_KINDS):
            raise ZenarmError("malformed", f"{item}.status.kind at byte {at}: unknown kind {kind}")
        count_at = r.at
        count = r.take("<B", f"{item} number of joints")
        if count != 0xFF and count > MAX_JOINTS:
            raise ZenarmError("too-large", f"{item} number of joints at byte {count_at}: {count}, "
                                           f"more than {MAX_JOINTS}")
        status = {"kind": _KINDS[kind]}
        if kind == 1:
            status["position_error_m"] = r.finite(f"{item}.status.position_error_m")
            status["orientation_error_rad"] = r.finite(f"{item}.status.orientation_error_rad")
        elif kind == 2:
            status["distance_m"] = r.finite(f"{item}.status.distance_m")
        elif kind == 3:
            at = r.at
            reason = r.take("<B", f"{item}.status.reason")
            if reason >= len(_REASONS):
                raise ZenarmError("malformed", f"{item}.status.reason at byte {at}: unknown reason {reason}")
            status["reason"] = _REASONS[reason]
        elif kind == 4:
            at = r.at
            size = r.take("<H", f"{item}.status.message length")
            if size > MAX_ITEM_MESSAGE_BYTES:
                raise ZenarmError("too-large", f"{item}.status.message length at byte {at}: {size}, "
                                               f"more than {MAX_ITEM_MESSAGE_BYTES}")
            if size > r.left():
                raise ZenarmError("malformed", f"{item}.status.message length at byte {at}: {size}, "
                                               f"{r.left()} bytes left")
            status["message"] = r.text(size, f"{item}.status.message")
        joints = None
        if count != 0xFF:
            if 8 * count > r.left():
                raise ZenarmError("malformed", f"{item} number of joints at byte {count_at}: {count} joints need "
                                               f"{8 * count} bytes, {r.left()} left")
            joints = [r.finite(f"{item}.joints[{j}]") for j in range(count)]
        results.append({"status": status, "joints": joints})
    if r.left():
        raise ZenarmError("malformed", f"IkBatchReply: the frame ends at byte {r.at} but has {len(data)} bytes")
    return {"v": v, "solver": solver, "results": results, "partial": partial == 1, "time_us": time_us}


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

    def _kin(self, solver, service):
        """The selector of a kinematics service, naming this session as the client: a node
        serves its clients' requests in turns (docs/protocol.md, "Kinematics")."""
        return f"zenarm/{self.robot}/kin/{solver}/{service}?client={self.session.zid()}"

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
        return self._ask(self._kin(solver, "fk"), {"v": VERSION, "joints": list(joints_rad)},
                         "FkRequest")

    def ik(self, position_m, quaternion_wxyz, current=None, solver="analytic"):
        """Inverse kinematics on the kinematics node: the IkReply (all solutions, the chosen one)."""
        msg = {"v": VERSION, "pose": {"position_m": list(position_m), "quaternion_wxyz": list(quaternion_wxyz)}}
        if current is not None:
            msg["current"] = list(current)
        return self._ask(self._kin(solver, "ik"), msg, "IkRequest")

    def ik_batch(self, poses, seed, solver="analytic", chain=False, options=None, binary=True, timeout=10.0,
                 sizes=False):
        """IK of a batch of flange poses on the kinematics node: the IkBatchReply as a dict
        (the JSON form, whichever layout was spoken); with `sizes`, (reply, request bytes,
        reply bytes).

        `poses` are (position_m, quaternion_wxyz) pairs (or Pose dicts), `seed` the joints
        the batch starts from, `chain` seeds each pose with the previous answer. With
        `binary` (the default) the request and its reply go in the fixed little-endian
        layout, else as JSON. A `partial` reply answers the first poses only: ask again for
        the rest. A refusal (`ErrorReply`, JSON either way) raises ZenarmError with its code.
        """
        if binary:
            payload = encode_ik_batch_request(poses, seed, chain, options)
        else:
            pairs = [_pose_parts(p) for p in poses]
            msg = {"v": VERSION, "poses": [{"position_m": p, "quaternion_wxyz": q} for p, q in pairs],
                   "chain": bool(chain)}
            if seed is not None:
                msg["seed"] = list(seed)
            if options is not None:
                msg["options"] = dict(options)
                if "weights" in options:
                    msg["options"]["weights"] = list(options["weights"])
            payload = json.dumps(msg).encode()
        reply, size = self._ask_ik_batch(solver, payload, binary, timeout)
        return (reply, len(payload), size) if sizes else reply

    def _ask_ik_batch(self, solver, payload, binary, timeout=10.0):
        """Sends `payload` (bytes) on `kin/<solver>/ik_batch` as the binary layout or as JSON;
        returns (the reply as a dict, its payload's size)."""
        key = self._kin(solver, "ik_batch")
        encoding = zenoh.Encoding(BATCH_REQUEST_BINARY) if binary else _encoding("IkBatchRequest")
        for reply in self.session.get(key, payload=payload, encoding=encoding, timeout=timeout):
            sample = reply.ok if reply.ok is not None else reply.err
            data = sample.payload.to_bytes()
            if reply.ok is not None and str(sample.encoding) == BATCH_REPLY_BINARY:
                if not binary:
                    raise ZenarmError("wrong-encoding", f"a binary reply to a JSON batch on {key}")
                return decode_ik_batch_reply(data), len(data)
            try:
                msg = json.loads(data)
            except ValueError:
                raise ZenarmError("error-reply", f"a reply on {key} that is neither the layout nor JSON "
                                                 f"({sample.encoding})") from None
            err = msg if isinstance(msg, dict) else {}
            if reply.err is not None or "code" in err:
                raise ZenarmError(err.get("code", "error-reply"), err.get("message", f"an error reply on {key}"))
            if binary:
                raise ZenarmError("wrong-encoding", f"a JSON reply ({sample.encoding}) to a binary batch on {key}")
            return msg, len(data)
        raise ZenarmError("no-answer", f"nobody answered on {key}: is `zenarm up` running?")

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
