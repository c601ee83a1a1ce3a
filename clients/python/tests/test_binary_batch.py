"""Checks of the binary batch layout (docs/protocol.md, "Binary batches") in the Python client.

First pure checks, no network: the request's bytes against the doc's table, hand-built reply
frames (struct here, not the client's decoder) of each status kind, and malformed frames
refused. Then, against a running `zenarm up` (endpoint as argv[1]): a batch asked in the
layout and in JSON gives the same answers, the answers' FK gives the poses asked, the
layout's reply is the smaller, and the documented refusals come with their codes.

    python3 clients/python/tests/test_binary_batch.py --offline                # the pure checks only
    python3 clients/python/tests/test_binary_batch.py tcp/127.0.0.1:7447      # and the live ones
"""

import json
import math
import os
import random
import re
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from zenarm_client import Client, ZenarmError, decode_ik_batch_reply, encode_ik_batch_request  # noqa: E402


def expect_error(code, f, *args, **kw):
    """Calls f; it must raise ZenarmError with `code` (a string or a tuple of the codes accepted)."""
    codes = code if isinstance(code, tuple) else (code,)
    try:
        f(*args, **kw)
    except ZenarmError as e:
        assert e.code in codes, f"expected {code}, got {e.code}: {e}"
        return e
    raise AssertionError(f"expected the error {code}")


# ---- hand-built reply frames (the doc's table, with struct alone) -----------------------------

def reply_frame(items, n=None, partial=0, solver=b"analytic", solver_len=None, reserved=0, magic=b"ZBR1", v=2,
                time_us=12.5):
    """magic, u32 v, u32 n, u8 partial, u8 solver length, u16 reserved, f64 time_us, solver, items."""
    head = magic + struct.pack("<IIBBHd", v, len(items) if n is None else n, partial,
                               len(solver) if solver_len is None else solver_len, reserved, time_us)
    return head + solver + b"".join(items)


Q = [0.1, 0.5, 1.4, 0.2, 0.7, -0.3]


def exact(joints=Q, count=None):
    return struct.pack(f"<BB{len(joints)}d", 0, len(joints) if count is None else count, *joints)


def approximate(pe, oe, joints=Q):
    return struct.pack(f"<BBdd{len(joints)}d", 1, len(joints), pe, oe, *joints)


def unreachable(d):
    return struct.pack("<BBd", 2, 0xFF, d)


def no_admissible(reason, joints=None):
    if joints is None:
        return struct.pack("<BBB", 3, 0xFF, reason)
    return struct.pack(f"<BBB{len(joints)}d", 3, len(joints), reason, *joints)


def invalid_input(message, size=None):
    return struct.pack("<BBH", 4, 0xFF, len(message) if size is None else size) + message


def offline():
    """The pure checks; returns the number of frames decoded or refused."""
    checked = 0
    # -- the request, byte by byte against the table
    seed = [0.0, 0.5, 1.5, 0.0, 0.8, 0.0]
    poses = [([0.374, 0.049, 0.32], [0.0, 0.0, 1.0, 0.0]),
             ({"position_m": [0.1, 0.2, 0.3], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]}),
             ([-0.25, 0.0, 0.5], [0.5, 0.5, 0.5, 0.5])]
    b = encode_ik_batch_request(poses, seed)
    assert len(b) == 16 + 8 * 6 + 56 * 3 == 232, len(b)
    assert b[0:4] == b"ZBQ1", b[0:4]
    assert b[4:8] == b"\x02\x00\x00\x00", b[4:8]          # v = 2, u32 little-endian
    assert b[8:12] == b"\x03\x00\x00\x00", b[8:12]        # n = 3
    assert b[12:16] == bytes([0, 0, 0, 6]), b[12:16]      # chain 0, frame not given, flags 0, k = 6
    assert list(struct.unpack_from("<6d", b, 16)) == seed
    assert b[16 + 8 * 1:16 + 8 * 2] == bytes.fromhex("000000000000e03f")  # seed[1] = 0.5, binary64 LE
    assert list(struct.unpack_from("<7d", b, 64)) == [0.374, 0.049, 0.32, 0.0, 0.0, 1.0, 0.0]
    assert list(struct.unpack_from("<7d", b, 64 + 56)) == [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]
    assert b[64 + 56 + 24:64 + 56 + 32] == bytes.fromhex("000000000000f03f")  # its w = 1.0
    assert list(struct.unpack_from("<7d", b, 64 + 112)) == [-0.25, 0.0, 0.5, 0.5, 0.5, 0.5, 0.5]
    b = encode_ik_batch_request(poses[:1], seed, chain=True)
    assert len(b) == 16 + 48 + 56 and b[12] == 1, b[:16]
    b = encode_ik_batch_request([], None)
    assert b == b"ZBQ1" + bytes([2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), b
    # every option: frame, the two booleans in bits 0-1, then the given ones in the table's order
    opts = {"frame": "tcp", "keep_configuration": True, "nearest_reachable": True, "position_tolerance_m": 1e-9,
            "orientation_tolerance_rad": 2e-9, "time_budget_ms": 5, "seed": 0x0102030405060708,
            "weights": [1, 2, 3, 4, 5, 6]}
    b = encode_ik_batch_request(poses[:2], seed, options=opts)
    k = 16 + 48
    assert len(b) == k + 1 + 6 * 8 + 8 + 8 + 8 + 8 + 2 * 56, len(b)
    assert b[13] == 2 and b[14] == 0b0111_1111 and b[15] == 6, b[12:16]
    assert b[k] == 6 and list(struct.unpack_from("<6d", b, k + 1)) == [1, 2, 3, 4, 5, 6]
    k += 1 + 48
    assert struct.unpack_from("<ddd", b, k) == (1e-9, 2e-9, 5.0), struct.unpack_from("<ddd", b, k)
    assert b[k + 24:k + 32] == bytes([8, 7, 6, 5, 4, 3, 2, 1]), b[k + 24:k + 32]  # options.seed, u64 LE
    assert list(struct.unpack_from("<7d", b, k + 32)) == [0.374, 0.049, 0.32, 0.0, 0.0, 1.0, 0.0]
    b = encode_ik_batch_request(poses[:1], seed, options=dict(opts, keep_configuration=False,
                                                                nearest_reachable=False, frame="flange"))
    assert b[13] == 1 and b[14] == 0b0111_1100, b[12:16]
    # each option alone: its flag bit, its bytes right after the seed, then the pose
    for name, value, bit, packed in (("keep_configuration", True, 0, b""), ("nearest_reachable", True, 1, b""),
                                     ("position_tolerance_m", 1e-7, 2, struct.pack("<d", 1e-7)),
                                     ("orientation_tolerance_rad", 3e-7, 3, struct.pack("<d", 3e-7)),
                                     ("time_budget_ms", 7.5, 4, struct.pack("<d", 7.5)),
                                     ("seed", 42, 5, struct.pack("<Q", 42)),
                                     ("weights", [0.5, 2.0], 6, bytes([2]) + struct.pack("<2d", 0.5, 2.0))):
        b = encode_ik_batch_request(poses[:1], seed, options={name: value})
        assert b[13] == 0 and b[14] == 1 << bit, (name, b[12:16])
        assert b[64:] == packed + b[-56:] and len(b) == 16 + 48 + len(packed) + 56, (name, len(b))
    assert encode_ik_batch_request(poses[:1], seed, options={"keep_configuration": False})[14] == 0
    expect_error("malformed", encode_ik_batch_request, poses, seed, options={"speed": 1})
    expect_error("malformed", encode_ik_batch_request, [([0, 0, 0], [1, 0, 0])], seed)
    expect_error("invalid-value", encode_ik_batch_request, poses, seed, options={"frame": "base"})
    expect_error("invalid-value", encode_ik_batch_request, poses, seed, options={"seed": -1})

    # -- replies of each kind, built by hand
    msg = "pose 4: a quaternion of norm 2".encode()
    items = [exact(), approximate(1e-4, 2e-4), unreachable(0.25), no_admissible(0), no_admissible(1, Q),
             invalid_input(msg), exact([], count=0)]
    assert len(items[0]) == 50  # "50 bytes an exact answer of six joints"
    frame = reply_frame(items, partial=1)
    assert len(frame) == 24 + 8 + sum(map(len, items))
    r = decode_ik_batch_reply(frame)
    checked += 1
    assert r == {"v": 2, "solver": "analytic", "partial": True, "time_us": 12.5, "results": [
        {"status": {"kind": "exact"}, "joints": Q},
        {"status": {"kind": "approximate", "position_error_m": 1e-4, "orientation_error_rad": 2e-4}, "joints": Q},
        {"status": {"kind": "unreachable", "distance_m": 0.25}, "joints": None},
        {"status": {"kind": "no-admissible", "reason": "joint-limits"}, "joints": None},
        {"status": {"kind": "no-admissible", "reason": "configuration"}, "joints": Q},
        {"status": {"kind": "invalid-input", "message": "pose 4: a quaternion of norm 2"}, "joints": None},
        {"status": {"kind": "exact"}, "joints": []}]}, r
    r = decode_ik_batch_reply(reply_frame([], solver=b""))
    assert r == {"v": 2, "solver": "", "results": [], "partial": False, "time_us": 12.5}, r
    r = decode_ik_batch_reply(reply_frame([exact([0.5] * 16)], solver="é".encode() * 32))
    assert r["solver"] == "é" * 32 and r["results"][0]["joints"] == [0.5] * 16, r
    checked += 2

    # -- malformed frames: refused, with what and at which byte
    def refused(code, data, at=None):
        nonlocal checked
        e = expect_error(code, decode_ik_batch_reply, data)
        if at is not None:
            assert re.search(rf"at byte {at}\b", e.message), e.message
        checked += 1

    one = [exact()]  # solver "analytic": the first item at byte 32
    refused("malformed", reply_frame(one, magic=b"ZBQ1"), 0)
    refused("malformed", reply_frame(one, magic=b"zbr1"), 0)
    refused("wrong-version", reply_frame(one, v=3), 4)
    refused("malformed", reply_frame(one)[:-1])
    refused("malformed", reply_frame(one) + b"\x00", 82)
    refused("malformed", reply_frame([]) + b"\x00", 32)
    refused("too-large", reply_frame([exact([0.0] * 17)]), 33)       # joints count 17, all 17 there
    refused("malformed", reply_frame([exact([0.0] * 5, count=6)]), 33)  # six joints said, five there
    refused("malformed", reply_frame(one, reserved=1), 14)
    refused("malformed", reply_frame(one, reserved=0x100), 14)
    refused("malformed", reply_frame(one, n=2), 82)                   # the second item is missing
    refused("malformed", reply_frame(one, n=26), 8)                   # 26 items cannot fit in 50 bytes
    refused("too-large", reply_frame(one, n=10_001), 8)
    refused("malformed", reply_frame(one, n=0))                       # the item is then a byte too many
    refused("malformed", reply_frame([], solver=b"analytic", solver_len=9), 13)
    refused("too-large", reply_frame([], solver=b"x" * 65), 13)
    refused("malformed", reply_frame([], solver=b"\xff\xfe"), 24)
    refused("malformed", reply_frame(one, partial=2), 12)
    refused("malformed", reply_frame([struct.pack("<BB", 5, 0xFF)]), 32)  # kind 5
    refused("malformed", reply_frame([no_admissible(2)]), 34)             # reason 2
    refused("malformed", reply_frame([invalid_input(b"abc", size=4)]), 34)
    refused("too-large", reply_frame([invalid_input(b"a" * 1025)]), 34)
    refused("malformed", reply_frame([invalid_input(b"\xc3")]), 36)
    refused("invalid-value", reply_frame([exact([0.0, math.nan, 0.0, 0.0, 0.0, 0.0])]), 42)
    refused("invalid-value", reply_frame([unreachable(math.inf)]), 34)
    refused("invalid-value", reply_frame(one, time_us=math.nan), 16)
    refused("too-large", b"ZBR1" + bytes(4 * 1024 * 1024))
    decode_ik_batch_reply(reply_frame([invalid_input(b"a" * 1024)]))
    for cut in range(len(reply_frame(items))):  # every truncation of a valid frame
        refused(("malformed", "too-large"), reply_frame(items)[:cut])
    # one byte set anywhere to anything: decoded or refused with ZenarmError, never another exception
    rng = random.Random(29)
    for _ in range(20_000):
        bad = bytearray(frame)
        bad[rng.randrange(len(bad))] = rng.randrange(256)
        try:
            decode_ik_batch_reply(bytes(bad))
        except ZenarmError:
            pass
        checked += 1
    return checked


# ---- against zenarm up -----------------------------------------------------------------------

def max_diff(a, b):
    return max((abs(x - y) for x, y in zip(a, b)), default=0.0)


def same_answers(rb, rj):
    """The binary reply and the JSON one: the same statuses, joints within 1e-12 rad."""
    assert rb["v"] == rj["v"] == 2 and rb["solver"] == rj["solver"] and rb["partial"] == rj["partial"], (rb, rj)
    assert len(rb["results"]) == len(rj["results"]), (len(rb["results"]), len(rj["results"]))
    worst = 0.0
    for i, (a, b) in enumerate(zip(rb["results"], rj["results"])):
        sa, sb = a["status"], b["status"]
        assert set(sa) == set(sb) and sa["kind"] == sb["kind"], (i, sa, sb)
        for f in sa:
            if f != "kind":
                assert sa[f] == sb[f] if isinstance(sa[f], str) else abs(sa[f] - sb[f]) <= 1e-12, (i, sa, sb)
        assert (a["joints"] is None) == (b["joints"] is None), (i, a, b)
        if a["joints"] is not None:
            assert len(a["joints"]) == len(b["joints"]), (i, a, b)
            worst = max(worst, max_diff(a["joints"], b["joints"]))
    assert worst <= 1e-12, worst
    return worst


def fk_matches(c, poses, reply):
    """Each exact answer's FK is the pose asked (1e-6 m, and the quaternion up to its sign)."""
    worst = 0.0
    for pose, res in zip(poses, reply["results"]):
        if res["status"]["kind"] != "exact":
            continue
        got = c.fk(res["joints"])["flange"]
        dp = max_diff(got["position_m"], pose["position_m"])
        q, p = got["quaternion_wxyz"], pose["quaternion_wxyz"]
        dq = min(max_diff(q, p), max_diff(q, [-x for x in p]))
        assert dp <= 1e-6 and dq <= 1e-6, (pose, got, dp, dq)
        worst = max(worst, dp)
    return worst


def live(ep):
    figures = {"poses": 0, "binary_request_bytes": 0, "json_request_bytes": 0, "binary_bytes": 0, "json_bytes": 0,
               "max_joint_diff": 0.0, "max_fk_error_m": 0.0}
    with Client(ep) as c:
        # A few joint vectors, each a pose, and one pose out of reach; then a chained path.
        qs = [[0.1, 0.5, 1.4, 0.2, 0.7, -0.3], [0.0, 0.5, 1.5, 0.0, 0.8, 0.0], [-0.6, 0.3, 1.2, 0.5, -0.6, 0.9],
              [0.6, -0.2, 1.7, -0.8, 1.0, 0.4], [1.2, 0.8, 0.9, 1.5, 0.5, -1.2]]
        far = {"position_m": [5.0, 0.0, 0.5], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]}
        qa, qb = qs[0], [0.5, 0.2, 1.0, -0.4, 1.1, 0.6]
        path = [[a + (b - a) * i / 49 for a, b in zip(qa, qb)] for i in range(50)]
        batches = [([c.fk(q)["flange"] for q in qs] + [far], qs[0], False),
                   ([c.fk(q)["flange"] for q in path], path[0], True)]
        for poses, seed, chain in batches:
            rb, qb_bytes, rb_bytes = c.ik_batch(poses, seed, chain=chain, binary=True, sizes=True)
            rj, qj_bytes, rj_bytes = c.ik_batch(poses, seed, chain=chain, binary=False, sizes=True)
            assert not rb["partial"] and len(rb["results"]) == len(poses), rb
            figures["max_joint_diff"] = max(figures["max_joint_diff"], same_answers(rb, rj))
            kinds = [r["status"]["kind"] for r in rb["results"]]
            want = ["exact"] * len(poses) if chain else ["exact"] * len(qs) + ["unreachable"]
            assert kinds == want, kinds
            figures["max_fk_error_m"] = max(figures["max_fk_error_m"], fk_matches(c, poses, rb))
            if chain:  # each pose seeded with the previous answer: the path itself comes back
                worst = max(max_diff(r["joints"], q) for r, q in zip(rb["results"], path))
                assert worst <= 1e-6, worst
            print(f"{len(poses)} poses, chain {chain}: request {qb_bytes} B binary / {qj_bytes} B JSON, "
                  f"reply {rb_bytes} B binary / {rj_bytes} B JSON")
            assert rb_bytes < rj_bytes and qb_bytes < qj_bytes, (rb_bytes, rj_bytes, qb_bytes, qj_bytes)
            figures["poses"] += len(poses)
            figures["binary_request_bytes"] += qb_bytes
            figures["json_request_bytes"] += qj_bytes
            figures["binary_bytes"] += rb_bytes
            figures["json_bytes"] += rj_bytes
        pose = batches[0][0][0]
        # "the quaternion must have unit norm (within 1e-6)"; "`invalid-value` (a value out of its range)"
        bad = [pose, {"position_m": pose["position_m"], "quaternion_wxyz": [1.0, 0.1, 0.0, 0.0]}]
        for binary in (True, False):
            expect_error("invalid-value", c.ik_batch, bad, qs[0], binary=binary)
            # "(at most 10 000 poses, else `too-large`; …)"
            expect_error("too-large", c.ik_batch, [pose] * 10_001, qs[0], binary=binary, timeout=30.0)
        # "a NaN or an infinity is `invalid-value` naming the field (`poses[2].position_m[1]`)"
        nan = [pose, pose, {"position_m": [pose["position_m"][0], math.nan, 0.3],
                            "quaternion_wxyz": pose["quaternion_wxyz"]}]
        e = expect_error("invalid-value", c.ik_batch, nan, qs[0])
        assert "poses[2].position_m[1]" in e.message, e.message
        # Frames the layout refuses: "a frame must end exactly where its counts say"; counts
        # "against the bytes left … (`too-large` or `malformed`, saying at which byte)".
        good = encode_ik_batch_request([pose], qs[0])
        assert c.ik_batch([pose], qs[0])["results"][0]["status"]["kind"] == "exact"
        # (A count's refusal says at which byte; for the others the doc names no code: either.)
        either = ("malformed", "invalid-value")
        for name, frame, codes, says_byte in (
                ("wrong magic", b"ZBR1" + good[4:], ("malformed",), False),
                ("cut by one byte", good[:-1], ("malformed",), False),
                ("one byte too many", good + b"\x00", ("malformed",), False),
                ("n = 2 with one pose", good[:8] + struct.pack("<I", 2) + good[12:], ("malformed",), True),
                ("n = 10 001 with one pose", good[:8] + struct.pack("<I", 10_001) + good[12:],
                 ("too-large", "malformed"), True),
                ("k = 17, all there", good[:15] + bytes([17]) + good[16:] + bytes(8 * 11), ("too-large",), True),
                ("flags bit 7", good[:14] + bytes([0x80]) + good[15:], either, False),
                ("chain = 2", good[:12] + bytes([2]) + good[13:], either, False),
                ("frame = 3", good[:13] + bytes([3]) + good[14:], either, False)):
            e = expect_error(codes, c._ask_ik_batch, "analytic", frame, True)
            assert not says_byte or "byte" in e.message, (name, e.message)
    return figures


def main(argv):
    checked = offline()
    print(f"binary batch, pure checks: ok ({checked} frames)")
    if "--offline" in argv:
        return
    args = [a for a in argv if not a.startswith("--")]
    figures = live(args[0] if args else "tcp/127.0.0.1:7447")
    print("binary batch: ok")
    print(json.dumps(figures))


if __name__ == "__main__":
    main(sys.argv[1:])
