"""SOEM as the EtherCAT MainDevice (through pysoem, from PyPI) against zenarm's emulated
CiA 402 drives: a master this project did not write, so that the emulator's readings of
ETG.1000 and CiA 402 are checked by someone else's.

Run by clients/cli/tests/ethercat_soem.rs inside the MainDevice's network namespace:
    python3 ethercat_soem.py <interface>
Each check is one JSON line on stdout ({"check": …, "ok": …, "detail": …}); a line
`ask <command>` asks the test to pass <command> to the emulator (a fault, its clearing, its
SYNC0 counters) and waits for the answer on stdin. Exits 1 when a check failed.
"""

import json
import struct
import sys
import time

import pysoem

IFACE = sys.argv[1]
DRIVES = 6
NAME = "zenarm emulated CiA 402 drive"
VENDOR, PRODUCT = 0x0ECA, 0x0402
# zenarm's PDO mapping (docs/ethercat.md): 11 bytes out, 17 in.
RX_PDO = [0x60400010, 0x60600008, 0x607A0020, 0x60FF0020]
TX_PDO = [0x60410010, 0x60610008, 0x60640020, 0x606C0020, 0x603F0010, 0x60FD0020]
OUT = struct.Struct("<HbiI")  # controlword, mode, target position, target velocity (as u32)
IN = struct.Struct("<HbiiHI")  # statusword, mode display, position, velocity, error code, DI
PERIOD_NS = 1_000_000

failed = []


def check(name, ok, detail=""):
    print(json.dumps({"check": name, "ok": bool(ok), "detail": str(detail)}), flush=True)
    if not ok:
        failed.append(name)
    return ok


def ask(command):
    """The emulator's answer to `command`, through the test."""
    print(f"ask {command}", flush=True)
    return sys.stdin.readline().strip()


master = pysoem.Master()
master.open(IFACE)

# Discovery and the SII, of a fresh emulator (its EEPROM read 8 bytes at a time).
n = master.config_init()
check("discovery: six SubDevices", n == DRIVES, n)
for k, s in enumerate(master.slaves):
    check(f"SII of drive {k + 1}: name and identity", (s.name, s.man, s.id) == (NAME, VENDOR, PRODUCT),
          (s.name, hex(s.man), hex(s.id)))


def map_pdos(pos):
    """PDO mapping over CoE SDOs in PRE-OP (pysoem calls it from config_map)."""
    s = master.slaves[pos]
    s.sdo_write(0x1C12, 0, bytes([0]))
    s.sdo_write(0x1C13, 0, bytes([0]))
    for index, entries in ((0x1600, RX_PDO), (0x1A00, TX_PDO)):
        s.sdo_write(index, 0, bytes([0]))
        for i, e in enumerate(entries, start=1):
            s.sdo_write(index, i, struct.pack("<I", e))
        s.sdo_write(index, 0, bytes([len(entries)]))
    s.sdo_write(0x1C12, 1, struct.pack("<H", 0x1600))
    s.sdo_write(0x1C12, 0, bytes([1]))
    s.sdo_write(0x1C13, 1, struct.pack("<H", 0x1A00))
    s.sdo_write(0x1C13, 0, bytes([1]))
    s.sdo_write(0x6060, 0, bytes([8]))


for s in master.slaves:
    s.config_func = map_pdos
size = master.config_map()
check("PDOs mapped: 6 × (11 out + 17 in) bytes", size == DRIVES * 28, size)
for k, s in enumerate(master.slaves):
    check(f"drive {k + 1}: process data sizes", (len(s.output), len(s.input)) == (11, 17),
          (len(s.output), len(s.input)))

# SDOs: reads, and refused writes with CiA 301's abort codes.
s1 = master.slaves[0]
check("SDO read 0x1018:1 (vendor)", struct.unpack("<I", s1.sdo_read(0x1018, 1))[0] == VENDOR)
check("SDO read 0x1000 (CiA 402 device)", struct.unpack("<I", s1.sdo_read(0x1000, 0))[0] & 0xFFFF == 402)
check("SDO read 0x6502 (CSP and CSV)", struct.unpack("<I", s1.sdo_read(0x6502, 0))[0] & 0x180 == 0x180)
check("SDO read 0x1008 (name, a normal upload)", s1.sdo_read(0x1008, 0).decode() == NAME)


def abort_of(f):
    try:
        f()
    except pysoem.SdoError as e:
        return e.abort_code
    return None


for what, f, code in (
    ("write of read-only 0x6041", lambda: s1.sdo_write(0x6041, 0, b"\x00\x00"), 0x06010002),
    ("mode 1 (not supported) into 0x6060", lambda: s1.sdo_write(0x6060, 0, b"\x01"), 0x06090030),
    ("read of absent 0x1234", lambda: s1.sdo_read(0x1234, 0), 0x06020000),
    ("read of absent sub-index 0x1018:9", lambda: s1.sdo_read(0x1018, 9), 0x06090011),
):
    got = abort_of(f)
    check(f"SDO abort: {what}", got == code, hex(got) if got is not None else "no abort")

# Distributed clocks, SYNC0 at 1 ms; SAFE-OP; OP with valid outputs.
check("DC configured", master.config_dc())
for s in master.slaves:
    s.dc_sync(True, PERIOD_NS, PERIOD_NS // 2)
check("SAFE-OP", master.state_check(pysoem.SAFEOP_STATE, 500_000) == pysoem.SAFEOP_STATE)

outputs = [[0x06, 8, 0, 0] for _ in range(DRIVES)]


def cycle(n=1):
    """`n` process-data cycles (~1 ms apart): the outputs out, the inputs back."""
    wkc = 0
    for _ in range(n):
        for s, o in zip(master.slaves, outputs):
            s.output = OUT.pack(o[0], o[1], o[2], o[3] & 0xFFFFFFFF)
        master.send_processdata()
        wkc = master.receive_processdata(2000)
        time.sleep(0.0008)
    return wkc


def inputs(k):
    return IN.unpack(bytes(master.slaves[k].input))


cycle(20)
master.state = pysoem.OP_STATE
master.write_state()
reached = False
for _ in range(500):
    cycle()
    if master.state_check(pysoem.OP_STATE, 1000) == pysoem.OP_STATE:
        reached = True
        break
check("OP", reached, master.state)
check("working counter: 3 per drive", cycle() == 3 * DRIVES, master.expected_wkc)
t0, _ = master.dc_time, cycle(100)
check("DC system time runs (100 cycles)", 0.05e9 < master.dc_time - t0 < 0.5e9, master.dc_time - t0)
sync = ask("sync0")
check("SYNC0 pulses from the drives' clocks", "pulses" in sync and " 0 pulses" not in sync, sync)

# CiA 402 through the PDOs on drive 1: shutdown → switch on → enable operation.
def state_of(k):
    sw = inputs(k)[0]
    for mask, val, name in ((0x4F, 0x40, "switch-on disabled"), (0x6F, 0x21, "ready to switch on"),
                            (0x6F, 0x23, "switched on"), (0x6F, 0x27, "operation enabled"),
                            (0x4F, 0x08, "fault")):
        if sw & mask == val:
            return name
    return hex(sw)


check("drive 1 starts switch-on disabled or ready", state_of(0) in ("switch-on disabled", "ready to switch on"),
      state_of(0))
for cw, want in ((0x06, "ready to switch on"), (0x07, "switched on"), (0x0F, "operation enabled")):
    outputs[0][0] = cw
    # Operation enabled waits for the power stage (the drive's power-on time).
    for _ in range(500):
        cycle()
        if state_of(0) == want:
            break
    check(f"controlword {cw:#06x} → {want}", state_of(0) == want, state_of(0))

# CSP: the target position ramps up by 50 increments a cycle; the actual follows.
p0 = inputs(0)[2]
outputs[0][2] = p0
for i in range(400):
    outputs[0][2] = p0 + 50 * i
    cycle()
p1 = inputs(0)[2]
check("CSP: the position follows a ramp of 20 000 increments", abs((p1 - p0) - 50 * 399) < 2000, p1 - p0)

# CSV: mode 9 through the PDO, 20 000 increments/s for 0.4 s.
outputs[0][1], outputs[0][3] = 9, 20000
p0 = inputs(0)[2]
cycle(400)
outputs[0][3] = 0
cycle(50)
p1 = inputs(0)[2]
check("CSV: mode display 9", inputs(0)[1] == 9, inputs(0)[1])
check("CSV: the position moved at the target velocity", 4000 < p1 - p0 < 12000, p1 - p0)
outputs[0][1] = 8
outputs[0][0] = 0x06
cycle(30)

# A fault: seen (statusword bit 3, 0x603F in the PDO and over SDO), refused while it lasts,
# reset after.
ask("fault 1 7500")
cycle(20)
check("fault seen in the statusword", state_of(0) == "fault", state_of(0))
check("fault code 0x7500 in the PDO", inputs(0)[4] == 0x7500, hex(inputs(0)[4]))
check("fault code 0x7500 over SDO (0x603F)", struct.unpack("<H", s1.sdo_read(0x603F, 0))[0] == 0x7500)
for cw in (0x00, 0x80, 0x00, 0x80):
    outputs[0][0] = cw
    cycle(5)
check("fault reset refused while the fault lasts", state_of(0) == "fault", state_of(0))
ask("clear 1")
for cw in (0x00, 0x80, 0x06):
    outputs[0][0] = cw
    cycle(10)
check("fault reset after it is gone", state_of(0) in ("switch-on disabled", "ready to switch on"), state_of(0))

# The sync manager watchdog: no process data for 250 ms → SAFE-OP with 0x001B.
time.sleep(0.25)
master.read_state()
s = master.slaves[0]
check("watchdog: SAFE-OP with the error flag", s.state == pysoem.SAFEOP_STATE + pysoem.STATE_ERROR, hex(s.state))
check("watchdog: AL status code 0x001B", s.al_status == 0x001B, hex(s.al_status))
for s in master.slaves:
    s.state = pysoem.OP_STATE + pysoem.STATE_ACK
    s.write_state()
back = False
for _ in range(300):
    cycle()
    if master.state_check(pysoem.OP_STATE, 1000) == pysoem.OP_STATE:
        back = True
        break
check("back to OP after the error is acknowledged", back)

master.state = pysoem.INIT_STATE
master.write_state()
master.close()
print(json.dumps({"failed": failed}), flush=True)
sys.exit(1 if failed else 0)
