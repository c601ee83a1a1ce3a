//! One emulated EtherCAT SubDevice: the EtherCAT SubDevice Controller's (ESC) register
//! and process memory (ETG.1000.4 / the ESC datasheets' register map), its SII EEPROM,
//! the AL state machine, sync managers, FMMUs, the CoE mailbox and the distributed clock,
//! with a [`Cia402`] drive as its application.
//!
//! Over 500 lines: one register map, read and written by every datagram, with the state
//! machine, sync managers, FMMUs and mailbox that act on writes to it; the unit tests are
//! beside it.

use crate::cia402::Cia402;
use crate::coe::{self, Dictionary};

/// Size of the ESC address space (registers below 0x1000, process RAM above).
pub const MEMORY: usize = 0x1_0000;
/// Mailbox out (MainDevice → SubDevice), SM0.
pub const MBX_OUT: u16 = 0x1000;
/// Mailbox in (SubDevice → MainDevice), SM1.
pub const MBX_IN: u16 = 0x1080;
/// Mailbox size (bytes) of both mailboxes.
pub const MBX_LEN: u16 = 128;
/// Process data outputs, SM2.
pub const PD_OUT: u16 = 0x1100;
/// Process data inputs, SM3.
pub const PD_IN: u16 = 0x1180;
/// The sync manager watchdog: without process data written for this long, a SubDevice in
/// OP falls back to SAFE-OP with AL status code 0x001B (the ESC default, 100 ms).
pub const SM_WATCHDOG_NS: u64 = 100_000_000;
/// Time a frame takes through one SubDevice and its cable (ns), for the DC port times.
pub const HOP_NS: u64 = 500;
/// The most the time control loop moves the system time per reference time written (ns):
/// 10 ns a write, 10 ppm at 1 kHz — a bound like a real ESC's speed counter, so that one
/// wild write (a MainDevice's initial zeros) cannot throw the clock.
pub const MAX_STEER_NS: i64 = 10;

/// AL status code: invalid requested state change.
pub const AL_INVALID_STATE_CHANGE: u16 = 0x0011;
/// AL status code: bootstrap not supported.
pub const AL_BOOTSTRAP: u16 = 0x0013;
/// AL status code: invalid mailbox configuration.
pub const AL_INVALID_MAILBOX: u16 = 0x0016;
/// AL status code: sync manager watchdog.
pub const AL_SM_WATCHDOG: u16 = 0x001B;
/// AL status code: invalid output configuration.
pub const AL_INVALID_OUTPUTS: u16 = 0x001D;
/// AL status code: invalid input configuration.
pub const AL_INVALID_INPUTS: u16 = 0x001E;

const INIT: u8 = 1;
const PREOP: u8 = 2;
const SAFEOP: u8 = 4;
const OP: u8 = 8;

/// A process-data write this close before the SYNC0 pulse that takes it nearly missed its
/// period (ns): the MainDevice's frames should arrive half a period from the pulses.
pub const NEAR_PULSE_NS: u64 = 100_000;

/// How a SubDevice's SYNC0 pulses met the process data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sync0Stats {
    /// Pulses generated.
    pub pulses: u64,
    /// Pulses that took a process-data write made since the previous pulse.
    pub fresh: u64,
    /// Of those, the writes within [`NEAR_PULSE_NS`] before their pulse.
    pub near: u64,
    /// The shortest time from a write to the pulse that took it (ns; `u64::MAX`: none yet).
    pub min_margin_ns: u64,
    /// System time of the last process-data write not yet taken by a pulse.
    pending_write: Option<u64>,
}

/// What changed in a SubDevice, for the emulator's event log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    /// The AL state changed (new state, status code).
    Al(u8, u16),
    /// The drive's controlword stopped asking for operation enabled (the power cut as the
    /// frames carry it).
    PowerCut,
    /// The controlword asks for operation enabled.
    PowerOn,
}

/// One emulated SubDevice.
pub struct Esc {
    mem: Vec<u8>,
    eeprom: Vec<u8>,
    /// The CiA 402 drive behind the ESC.
    pub drive: Cia402,
    /// Its object dictionary.
    pub dict: Dictionary,
    /// Offset of this SubDevice's local clock from the emulator's (ns).
    clock_offset: u64,
    /// What the time control loop has added to the system time so far (ns): each reference
    /// time written to 0x0910 moves it towards the reference by at most [`MAX_STEER_NS`].
    steer_ns: i64,
    /// Whether it is on the bus (a dropped SubDevice neither answers nor counts).
    pub present: bool,
    /// An AL state (2 PRE-OP, 4 SAFE-OP, 8 OP) this SubDevice refuses to enter, with the AL
    /// status code it gives (tests of a failed bring-up).
    pub refuse: Option<(u8, u16)>,
    last_step_ns: Option<u64>,
    step_rest_ns: u64,
    last_pd_write_ns: u64,
    /// The system time (ns) of the next SYNC0 pulse while SYNC0 is active.
    next_sync0: Option<u64>,
    /// SYNC0 pulses so far, and the process-data writes that came within
    /// [`NEAR_PULSE_NS`] before the pulse that took them (a frame that nearly missed its
    /// period), and the shortest margin of a write before its pulse (ns).
    pub sync0: Sync0Stats,
    was_enabled: bool,
    /// Events since the last [`Esc::take_events`].
    events: Vec<Event>,
}

fn put_u16(m: &mut [u8], at: usize, v: u16) {
    m[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_u32(m: &mut [u8], at: usize, v: u32) {
    m[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn get_u16(m: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([m[at], m[at + 1]])
}

fn get_u32(m: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([m[at], m[at + 1], m[at + 2], m[at + 3]])
}

fn get_u64(m: &[u8], at: usize) -> u64 {
    u64::from(get_u32(m, at)) | (u64::from(get_u32(m, at + 4)) << 32)
}

/// The most drive cycles one frame's arrival catches up (a second at 1 kHz): after a longer
/// silence the drive's grid skips ahead.
const MAX_CATCH_UP: u32 = 1000;

/// The SII EEPROM image (ETG.2010): identity, mailbox, and the strings, general, FMMU and
/// sync manager categories.
pub fn sii_image(serial: u32) -> Vec<u8> {
    let mut e = vec![0u8; 0x80];
    put_u32(&mut e, 0x08 * 2, coe::VENDOR_ID);
    put_u32(&mut e, 0x0A * 2, coe::PRODUCT_CODE);
    put_u32(&mut e, 0x0C * 2, coe::REVISION);
    put_u32(&mut e, 0x0E * 2, serial);
    put_u16(&mut e, 0x18 * 2, MBX_OUT);
    put_u16(&mut e, 0x19 * 2, MBX_LEN);
    put_u16(&mut e, 0x1A * 2, MBX_IN);
    put_u16(&mut e, 0x1B * 2, MBX_LEN);
    put_u16(&mut e, 0x1C * 2, 0x0004); // CoE
    put_u16(&mut e, 0x3E * 2, 0x0001); // 2 KiB
    put_u16(&mut e, 0x3F * 2, 0x0001);
    let category = |e: &mut Vec<u8>, kind: u16, mut data: Vec<u8>| {
        if data.len() % 2 == 1 {
            data.push(0);
        }
        e.extend_from_slice(&kind.to_le_bytes());
        e.extend_from_slice(&((data.len() / 2) as u16).to_le_bytes());
        e.extend_from_slice(&data);
    };
    // Strings (10): 1 = the device name, 2 = the group.
    let mut s = vec![2u8];
    for t in [coe::DEVICE_NAME, "Drives"] {
        s.push(t.len() as u8);
        s.extend_from_slice(t.as_bytes());
    }
    category(&mut e, 10, s);
    // General (30): group 2, image 0, order 1, name 1; CoE details: SDO, PDO assign and
    // configuration (0x0D: bit 1, SDO information, and bit 5, complete access, clear —
    // neither is implemented); one CiA 402 channel.
    let mut g = vec![0u8; 32];
    g[0] = 2;
    g[2] = 1;
    g[3] = 1;
    g[5] = 0x0D;
    g[9] = 1;
    category(&mut e, 30, g);
    // FMMU usage (40): outputs, inputs, sync manager status.
    category(&mut e, 40, vec![0x01, 0x02, 0x03, 0x00]);
    // Sync managers (41): start, length, control, status, enable, type.
    let mut sm = Vec::new();
    for (start, len, control, kind) in
        [(MBX_OUT, MBX_LEN, 0x26u8, 1u8), (MBX_IN, MBX_LEN, 0x22, 2), (PD_OUT, 0, 0x64, 3), (PD_IN, 0, 0x20, 4)]
    {
        sm.extend_from_slice(&start.to_le_bytes());
        sm.extend_from_slice(&len.to_le_bytes());
        sm.extend_from_slice(&[control, 0, 0x01, kind]);
    }
    category(&mut e, 41, sm);
    e.extend_from_slice(&0xFFFFu16.to_le_bytes());
    e.resize(2048, 0xFF);
    e
}

impl Esc {
    /// SubDevice number `position` (from 0) of a line of `count`, with `drive` behind it.
    pub fn new(position: usize, count: usize, drive: Cia402, increments: u32) -> Self {
        let serial = position as u32 + 1;
        let mut mem = vec![0u8; MEMORY];
        mem[0x0000] = 0xE0; // type (emulated ESC)
        mem[0x0001] = 1; // revision
        put_u16(&mut mem, 0x0002, 1); // build
        mem[0x0004] = 8; // FMMUs
        mem[0x0005] = 8; // sync managers
        mem[0x0006] = 8; // process RAM (KiB)
        mem[0x0007] = 0x0F; // ports 0 and 1: MII
        put_u16(&mut mem, 0x0008, 0x010C); // DC, 64-bit DC, enhanced DC sync
        let last = position + 1 == count;
        // DL status: PDI operational, watchdog reloaded, link on port 0 (and port 1 unless
        // the line ends here), communication on the linked ports, port 1 looped when open.
        let mut dl: u16 = 0x0003 | 0x0010 | 0x0200;
        if !last {
            dl |= 0x0020 | 0x0800;
        } else {
            dl |= 0x0400;
        }
        put_u16(&mut mem, 0x0110, dl);
        mem[0x0130] = INIT;
        mem[0x0502] = 0x40; // SII: 8-byte reads
        put_u16(&mut mem, 0x0400, 2498); // watchdog divider (100 µs)
        put_u16(&mut mem, 0x0420, 1000); // SM watchdog (100 ms)
        Self {
            mem,
            eeprom: sii_image(serial),
            drive,
            dict: Dictionary::new(serial, increments),
            clock_offset: 1_000_000_007 * (position as u64 + 1),
            steer_ns: 0,
            present: true,
            refuse: None,
            last_step_ns: None,
            step_rest_ns: 0,
            last_pd_write_ns: 0,
            next_sync0: None,
            sync0: Sync0Stats::default(),
            was_enabled: false,
            events: Vec::new(),
        }
    }

    /// The AL state (1 INIT, 2 PRE-OP, 4 SAFE-OP, 8 OP) and whether its error bit is set.
    pub fn al_state(&self) -> (u8, bool) {
        (self.mem[0x0130] & 0x0F, self.mem[0x0130] & 0x10 != 0)
    }

    /// The AL status code.
    pub fn al_code(&self) -> u16 {
        get_u16(&self.mem, 0x0134)
    }

    /// The configured station address.
    pub fn station_address(&self) -> u16 {
        get_u16(&self.mem, 0x0010)
    }

    /// Falls back to SAFE-OP with AL status `code` (as a SubDevice does on a local error,
    /// e.g. 0x001A synchronisation error).
    pub fn fall_to_safeop(&mut self, code: u16) {
        if self.al_state().0 == OP {
            self.set_al(SAFEOP, Some(code));
        }
    }

    /// The events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    fn set_al(&mut self, state: u8, error: Option<u16>) {
        let before = (self.mem[0x0130], self.al_code());
        match error {
            Some(code) => {
                self.mem[0x0130] = state | 0x10;
                put_u16(&mut self.mem, 0x0134, code);
            }
            None => {
                self.mem[0x0130] = state | (self.mem[0x0130] & 0x10);
            }
        }
        if (self.mem[0x0130], self.al_code()) != before {
            self.events.push(Event::Al(self.mem[0x0130], self.al_code()));
        }
    }

    /// A sync manager's (start, length, enabled).
    fn sm(&self, n: usize) -> (u16, u16, bool) {
        let b = 0x0800 + 8 * n;
        (get_u16(&self.mem, b), get_u16(&self.mem, b + 2), self.mem[b + 6] & 0x01 != 0)
    }

    fn mailbox_ok(&self) -> bool {
        let (s0, l0, e0) = self.sm(0);
        let (s1, l1, e1) = self.sm(1);
        e0 && e1 && s0 == MBX_OUT && s1 == MBX_IN && l0 == MBX_LEN && l1 == MBX_LEN
    }

    /// The AL control register was written.
    fn al_control(&mut self, v: u8) {
        let (cur, err) = self.al_state();
        let req = v & 0x0F;
        let ack = v & 0x10 != 0;
        if ack {
            self.mem[0x0130] &= !0x10;
            put_u16(&mut self.mem, 0x0134, 0);
        } else if err && req > cur {
            return; // an error must be acknowledged before going up
        }
        let next = match (cur, req) {
            (_, INIT) => Ok(INIT),
            (c, r) if r == c => Ok(c),
            (_, 3) => Err(AL_BOOTSTRAP),
            (INIT, PREOP) if self.mailbox_ok() => Ok(PREOP),
            (INIT, PREOP) => Err(AL_INVALID_MAILBOX),
            (PREOP, SAFEOP) => {
                let (_, l2, _) = self.sm(2);
                let (_, l3, _) = self.sm(3);
                if usize::from(l2) != self.dict.rx_len() {
                    Err(AL_INVALID_OUTPUTS)
                } else if usize::from(l3) != self.dict.tx_len() {
                    Err(AL_INVALID_INPUTS)
                } else {
                    Ok(SAFEOP)
                }
            }
            (SAFEOP, OP) => Ok(OP),
            (SAFEOP | OP, PREOP) => Ok(PREOP),
            (OP, SAFEOP) => Ok(SAFEOP),
            _ => Err(AL_INVALID_STATE_CHANGE),
        };
        let next = match (next, self.refuse) {
            (Ok(s), Some((r, code))) if s == r && s != cur => Err(code),
            (n, _) => n,
        };
        match next {
            Ok(s) => {
                if s == OP {
                    self.last_pd_write_ns = self.last_step_ns.unwrap_or(0);
                }
                self.set_al(s, None)
            }
            Err(code) => self.set_al(cur, Some(code)),
        }
    }

    /// Local clock (ns) at emulator time `t`.
    fn local(&self, t: u64) -> u64 {
        t.wrapping_add(self.clock_offset)
    }

    /// System time (ns) at emulator time `t`: the local clock plus the offset the MainDevice
    /// wrote (0x0920).
    fn system_time(&self, t: u64) -> u64 {
        self.local(t).wrapping_add(get_u64(&self.mem, 0x0920)).wrapping_add_signed(self.steer_ns)
    }

    /// `len` bytes of the register map at `addr` (tests: what a MainDevice left there).
    pub fn peek(&self, addr: u16, len: usize) -> &[u8] {
        let a = usize::from(addr);
        &self.mem[a..(a + len).min(MEMORY)]
    }

    /// The bits of byte `a` the MainDevice may write (ESC datasheets' register map): 0x0502
    /// (SII control) only bit 0, write enable — its bits 5–7 tell the EEPROM's size and how
    /// many bytes a read returns, read-only; 0x0503 only the command bits 0–2 (the error and
    /// busy flags above them are the ESC's); whole bytes elsewhere as [`Esc::writable`].
    fn write_mask(a: usize) -> u8 {
        match a {
            0x0502 => 0x01,
            0x0503 => 0x07,
            a if Self::writable(a) => 0xFF,
            _ => 0x00,
        }
    }

    /// Whether byte `a` may be written by the MainDevice.
    fn writable(a: usize) -> bool {
        match a {
            0x0000..=0x000F
            | 0x0110..=0x0111
            | 0x0130..=0x013F
            | 0x0900..=0x090F
            | 0x0918..=0x091F
            | 0x092C..=0x092F => false,
            0x0800..=0x087F => !matches!((a - 0x0800) % 8, 5 | 7),
            _ => a < MEMORY,
        }
    }

    /// A read of `out.len()` bytes at `addr` by a datagram passing this SubDevice at
    /// emulator time `t` (its own place on the line: the bus adds the hops before it).
    pub fn read(&mut self, addr: u16, out: &mut [u8], t: u64) {
        let a = usize::from(addr);
        let end = a + out.len();
        let overlaps = |s: usize, n: usize| a < s + n && s < end;
        if overlaps(0x0910, 8) {
            let st = self.system_time(t);
            self.mem[0x0910..0x0918].copy_from_slice(&st.to_le_bytes());
        }
        let (s3, l3, e3) = self.sm(3);
        // Under SYNC0 the inputs are the drive's at the last pulse (filled there); in free run
        // they are read as the frame passes.
        if e3 && !self.sync0_active() && overlaps(usize::from(s3), usize::from(l3)) {
            self.fill_inputs(usize::from(s3));
        }
        for (i, b) in out.iter_mut().enumerate() {
            *b = self.mem.get(a + i).copied().unwrap_or(0);
        }
        // Reading the last byte of the mailbox in empties it.
        let (s1, l1, e1) = self.sm(1);
        if e1 && l1 > 0 && overlaps(usize::from(s1) + usize::from(l1) - 1, 1) {
            self.mem[0x080D] &= !0x08;
        }
    }

    /// A write of `data` at `addr` by a datagram passing this SubDevice at emulator time `t`
    /// (its own place on the line), the `pos`-th of `count` on it.
    pub fn write(&mut self, addr: u16, data: &[u8], t: u64, pos: usize, count: usize) {
        let a = usize::from(addr);
        let end = a + data.len();
        for (i, b) in data.iter().enumerate() {
            let m = Self::write_mask(a + i);
            if m != 0 {
                self.mem[a + i] = (self.mem[a + i] & !m) | (b & m);
            }
        }
        let overlaps = |s: usize, n: usize| a < s + n && s < end;
        if overlaps(0x0120, 1) {
            self.al_control(self.mem[0x0120]);
        }
        if overlaps(0x0502, 2) {
            self.sii_command();
        }
        if overlaps(0x0900, 4) {
            // Latch the receive times: port 0 on the way out, port 1 on the way back.
            let t0 = self.local(t);
            let back = 2 * (count - 1 - pos) as u64 * HOP_NS;
            put_u32(&mut self.mem, 0x0900, t0 as u32);
            put_u32(&mut self.mem, 0x0904, if pos + 1 < count { t0.wrapping_add(back) as u32 } else { 0 });
            self.mem[0x0918..0x0920].copy_from_slice(&t0.to_le_bytes());
        }
        if overlaps(0x0910, 8) && data.len() >= 4 {
            // A reference time written (drift compensation): record the difference in the
            // sign-and-magnitude register 0x092C, and steer the system time towards it — the
            // ESC's time control loop, which changes its clock's speed by a bounded amount
            // (here: at most MAX_STEER_NS per write), so that the difference settles at 0.
            let mut b = [0u8; 8];
            let n = data.len().min(8);
            b[..n].copy_from_slice(&data[..n]);
            let written = u64::from_le_bytes(b);
            let own = self.system_time(t);
            // The times are a 64-bit clock that wraps: their difference too (a MainDevice may
            // write any time).
            let d = (own.wrapping_sub(written) as i64).wrapping_sub(i64::from(get_u32(&self.mem, 0x0928)));
            let v = if d < 0 {
                (d.unsigned_abs().min(0x7FFF_FFFF) as u32) | 0x8000_0000
            } else {
                d.min(0x7FFF_FFFF) as u32
            };
            put_u32(&mut self.mem, 0x092C, v);
            self.steer_ns -= d.clamp(-MAX_STEER_NS, MAX_STEER_NS);
        }
        let (s0, l0, e0) = self.sm(0);
        if e0 && l0 > 0 && overlaps(usize::from(s0) + usize::from(l0) - 1, 1) {
            self.mailbox(usize::from(s0), usize::from(l0));
        }
        let (s2, l2, e2) = self.sm(2);
        if e2 && l2 > 0 && overlaps(usize::from(s2), usize::from(l2)) {
            self.last_pd_write_ns = t;
            if self.sync0_active() {
                // Taken by the next SYNC0 pulse (a frame after its pulse is a period late).
                self.sync0.pending_write = Some(self.system_time(t));
            } else if self.al_state().0 == OP {
                self.take_outputs(usize::from(s2));
            }
        }
    }

    fn sii_command(&mut self) {
        let cmd = self.mem[0x0503] & 0x07;
        let word = get_u32(&self.mem, 0x0504) as usize;
        match cmd {
            0x01 => {
                for i in 0..8 {
                    self.mem[0x0508 + i] = self.eeprom.get(word * 2 + i).copied().unwrap_or(0xFF);
                }
            }
            0x02 if word * 2 + 1 < self.eeprom.len() => {
                self.eeprom[word * 2] = self.mem[0x0508];
                self.eeprom[word * 2 + 1] = self.mem[0x0509];
            }
            _ => {}
        }
        // Done at once: command bits and busy clear, errors stay clear.
        self.mem[0x0503] = 0;
    }

    /// The MainDevice filled the mailbox out: answer into the mailbox in.
    fn mailbox(&mut self, start: usize, len: usize) {
        // A mailbox too small for its header, or past the memory, is not served.
        if !(16..=usize::from(MBX_LEN)).contains(&len) || start + len > MEMORY {
            return;
        }
        let req = self.mem[start..start + len].to_vec();
        let n = usize::from(get_u16(&req, 0)).min(len - 6);
        let kind = req[5] & 0x0F;
        let counter = req[5] & 0x70;
        if kind != 0x03 {
            return; // only CoE
        }
        let preop = self.al_state().0 == PREOP;
        let payload = coe::serve(&mut self.dict, &mut self.drive, &req[6..6 + n], preop);
        let (s1, l1, _) = self.sm(1);
        let (s1, l1) = (usize::from(s1), usize::from(l1));
        if !(16..=usize::from(MBX_LEN)).contains(&l1) || s1 + l1 > MEMORY {
            return;
        }
        let mut resp = vec![0u8; l1];
        let m = payload.len().min(l1 - 6);
        put_u16(&mut resp, 0, m as u16);
        resp[5] = 0x03 | counter;
        resp[6..6 + m].copy_from_slice(&payload[..m]);
        self.mem[s1..s1 + l1].copy_from_slice(&resp);
        self.mem[0x080D] |= 0x08; // SM1: mailbox full
    }

    /// The mapped objects, in order, with their bit sizes.
    fn mapped(map: &[u32]) -> impl Iterator<Item = (u16, u8, usize)> + '_ {
        map.iter().map(|e| ((e >> 16) as u16, (e >> 8) as u8, (e & 0xFF) as usize / 8))
    }

    fn fill_inputs(&mut self, at: usize) {
        let mut off = at;
        for (index, sub, n) in Self::mapped(&self.dict.tx_map).collect::<Vec<_>>() {
            if let (Ok(bytes), Some(dst)) =
                (coe::read(&self.dict, &self.drive, index, sub), self.mem.get_mut(off..off + n))
            {
                let k = n.min(bytes.len());
                dst[..k].copy_from_slice(&bytes[..k]);
            }
            off += n;
        }
    }

    fn take_outputs(&mut self, at: usize) {
        let mut off = at;
        for (index, sub, n) in Self::mapped(&self.dict.rx_map).collect::<Vec<_>>() {
            let Some(bytes) = self.mem.get(off..off + n).map(<[u8]>::to_vec) else { break };
            let _ = coe::write(&mut self.dict, &mut self.drive, index, sub, &bytes, false);
            off += n;
        }
        let enabled = self.drive.controlword & 0x8F == 0x0F;
        if enabled != self.was_enabled {
            self.events.push(if enabled { Event::PowerOn } else { Event::PowerCut });
            self.was_enabled = enabled;
        }
    }

    /// SYNC0 and cyclic operation are active (0x0981 bits 0 and 1).
    pub fn sync0_active(&self) -> bool {
        self.mem[0x0981] & 0x03 == 0x03
    }

    /// Runs the drive up to emulator time `t` (this SubDevice's place on the line). Under
    /// SYNC0, once per pulse at the system times start (0x0990) + k·cycle (0x09A0) of its
    /// own distributed clock: at each pulse the drive takes the outputs in its sync
    /// manager (as the last frame before the pulse left them), steps one cycle, and its
    /// inputs are latched for the frames that follow. In free run (no SYNC0) it steps every
    /// 1 ms and takes its outputs as they are written. Supervises the SM watchdog.
    pub fn advance(&mut self, t: u64) {
        let op = self.al_state().0 == OP && self.present;
        if self.sync0_active() {
            let cycle = u64::from(get_u32(&self.mem, 0x09A0)).clamp(50_000, 100_000_000);
            let now = self.system_time(t);
            let mut next = self.next_sync0.unwrap_or_else(|| get_u64(&self.mem, 0x0990));
            let mut steps = 0;
            // Wrapping comparison: the clock is 64 bits and wraps.
            while (now.wrapping_sub(next) as i64) >= 0 && steps < MAX_CATCH_UP {
                self.pulse(next, cycle, op);
                next = next.wrapping_add(cycle);
                steps += 1;
            }
            if steps == MAX_CATCH_UP {
                // Long without frames: skip to the grid ahead (the drive held its target).
                let behind = now.wrapping_sub(next) / cycle + 1;
                next = next.wrapping_add(behind * cycle);
            }
            self.next_sync0 = Some(next);
            self.last_step_ns = Some(t);
        } else {
            self.next_sync0 = None;
            let cycle = 1_000_000;
            let Some(last) = self.last_step_ns else {
                self.last_step_ns = Some(t);
                return;
            };
            let mut elapsed = t.saturating_sub(last) + self.step_rest_ns;
            let mut steps = 0;
            while elapsed >= cycle && steps < MAX_CATCH_UP {
                self.drive.step(cycle as f64 * 1e-9, op);
                elapsed -= cycle;
                steps += 1;
            }
            self.step_rest_ns = if steps == MAX_CATCH_UP { 0 } else { elapsed };
            self.last_step_ns = Some(t);
        }
        if self.al_state().0 == OP && t.saturating_sub(self.last_pd_write_ns) > SM_WATCHDOG_NS {
            self.set_al(SAFEOP, Some(AL_SM_WATCHDOG));
        }
    }

    /// One SYNC0 pulse at system time `at`: the outputs taken, one drive cycle, the inputs
    /// latched.
    fn pulse(&mut self, at: u64, cycle: u64, op: bool) {
        let st = &mut self.sync0;
        st.pulses += 1;
        if let Some(w) = st.pending_write.take() {
            let margin = at.wrapping_sub(w);
            st.fresh += 1;
            st.min_margin_ns = if st.fresh == 1 { margin } else { st.min_margin_ns.min(margin) };
            if margin < NEAR_PULSE_NS {
                st.near += 1;
            }
        }
        let (s2, l2, e2) = self.sm(2);
        if op && e2 && l2 > 0 {
            self.take_outputs(usize::from(s2));
        }
        self.drive.step(cycle as f64 * 1e-9, op);
        let (s3, l3, e3) = self.sm(3);
        if e3 && l3 > 0 {
            self.fill_inputs(usize::from(s3));
        }
    }

    /// The FMMUs' view of a logical datagram: for each enabled FMMU overlapping
    /// `[log, log + len)`, the (offset in the datagram, physical address, bytes, read, write).
    pub fn fmmu_hits(&self, log: u32, len: usize) -> Vec<(usize, usize, usize, bool, bool)> {
        let mut v = Vec::new();
        for n in 0..8 {
            let b = 0x0600 + 16 * n;
            if self.mem[b + 12] & 0x01 == 0 {
                continue;
            }
            let start = get_u32(&self.mem, b);
            let flen = u32::from(get_u16(&self.mem, b + 4));
            let phys = usize::from(get_u16(&self.mem, b + 8));
            let kind = self.mem[b + 11];
            let lo = start.max(log);
            let hi = start.saturating_add(flen).min(log.saturating_add(len as u32));
            if lo < hi {
                v.push((
                    (lo - log) as usize,
                    phys + (lo - start) as usize,
                    (hi - lo) as usize,
                    kind & 0x01 != 0,
                    kind & 0x02 != 0,
                ));
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use zenarm_controller::config::DriveConfig;

    fn esc() -> Esc {
        Esc::new(0, 1, Cia402::new(&DriveConfig::default(), 0.0, 0), 16384)
    }

    #[test]
    fn the_sii_image_reads_back_through_the_registers() {
        let mut e = esc();
        // Word 0x08: the vendor ID.
        e.write(0x0502, &[0x00, 0x01, 0x08, 0x00, 0x00, 0x00], 0, 0, 1);
        let mut b = [0u8; 8];
        e.read(0x0508, &mut b, 0);
        assert_eq!(u32::from_le_bytes([b[0], b[1], b[2], b[3]]), coe::VENDOR_ID);
        let mut c = [0u8; 2];
        e.read(0x0502, &mut c, 0);
        assert_eq!(c[1] & 0x80, 0, "not busy");
    }

    #[test]
    fn the_sii_size_bits_are_read_only() {
        // A MainDevice's write of the control word must not clear "8-byte reads" (bit 6):
        // SOEM writes 0x0000 there first, and then reads 8 bytes at a time.
        let mut e = esc();
        e.write(0x0502, &[0x00, 0x00], 0, 0, 1);
        assert_eq!(e.peek(0x0502, 1)[0] & 0x40, 0x40, "8-byte reads");
        e.write(0x0502, &[0xFF, 0x00], 0, 0, 1);
        assert_eq!(e.peek(0x0502, 1)[0], 0x41, "write enable set, size bits unchanged");
        // The busy and error flags of 0x0503 are the ESC's, not the MainDevice's.
        e.write(0x0502, &[0x00, 0xF8], 0, 0, 1);
        assert_eq!(e.peek(0x0503, 1)[0] & 0xF8, 0);
    }

    #[test]
    fn under_sync0_outputs_apply_at_the_next_pulse_and_inputs_are_latched_there() {
        let mut e = esc();
        // SYNC0 every 1 ms from system time 10 ms (local clock + offset 0 here).
        let start = e.system_time(10_000_000);
        e.mem[0x0990..0x0998].copy_from_slice(&start.to_le_bytes());
        put_u32(&mut e.mem, 0x09A0, 1_000_000);
        e.mem[0x0981] = 0x03;
        e.advance(9_000_000);
        assert_eq!(e.sync0.pulses, 0, "before the start time");
        e.advance(10_000_000);
        assert_eq!(e.sync0.pulses, 1, "the first pulse at the start time");
        e.advance(12_500_000);
        assert_eq!(e.sync0.pulses, 3);
        e.advance(12_600_000);
        assert_eq!(e.sync0.pulses, 3, "no pulse between the grid's times");
    }

    /// Under SYNC0 a frame's outputs are taken at the next pulse, not when the frame
    /// arrives (issue 26: the drives latch their targets at SYNC0): written before pulse k
    /// they apply at k; written just after k they wait, unapplied, until k + 1.
    #[test]
    fn a_frame_after_its_pulse_applies_at_the_next_pulse_not_before() {
        let mut e = esc();
        // SM2 (the outputs: controlword, mode, target position) at 0x1100, enabled; OP.
        let len = e.dict.rx_len();
        assert_eq!(len, 7);
        e.mem[0x0810..0x0812].copy_from_slice(&0x1100u16.to_le_bytes());
        e.mem[0x0812..0x0814].copy_from_slice(&(len as u16).to_le_bytes());
        e.mem[0x0816] = 0x01;
        e.set_al(OP, None);
        // SYNC0 every 1 ms from t = 10 ms.
        let start = e.system_time(10_000_000);
        e.mem[0x0990..0x0998].copy_from_slice(&start.to_le_bytes());
        put_u32(&mut e.mem, 0x09A0, 1_000_000);
        e.mem[0x0981] = 0x03;
        let frame = |target: i32| {
            let mut b = vec![0x0F, 0x00, crate::cia402::MODE_CSP as u8];
            b.extend_from_slice(&target.to_le_bytes());
            b
        };
        e.advance(9_000_000);
        e.write(0x1100, &frame(1000), 9_500_000, 0, 1);
        e.advance(9_900_000);
        assert_eq!(e.drive.target_position, 0, "before its pulse the drive has not taken it");
        e.advance(10_000_000);
        assert_eq!(e.drive.target_position, 1000, "taken at the pulse after the frame");
        // A frame 100 µs after its pulse: a period late.
        e.write(0x1100, &frame(2000), 10_000_100, 0, 1);
        e.advance(10_999_000);
        assert_eq!(e.drive.target_position, 1000, "not applied when it arrived");
        e.advance(11_000_000);
        assert_eq!(e.drive.target_position, 2000, "applied at the next pulse");
        assert_eq!(e.sync0.pulses, 2);
    }

    #[test]
    fn preop_needs_the_mailbox_sync_managers_and_errors_latch_until_acknowledged() {
        let mut e = esc();
        e.write(0x0120, &[PREOP], 0, 0, 1);
        assert_eq!(e.al_state(), (INIT, true));
        assert_eq!(e.al_code(), AL_INVALID_MAILBOX);
        for (n, (start, ctl)) in [(MBX_OUT, 0x26u8), (MBX_IN, 0x22)].into_iter().enumerate() {
            let mut sm = [0u8; 8];
            sm[..2].copy_from_slice(&start.to_le_bytes());
            sm[2..4].copy_from_slice(&MBX_LEN.to_le_bytes());
            sm[4] = ctl;
            sm[6] = 1;
            e.write(0x0800 + 8 * n as u16, &sm, 0, 0, 1);
        }
        e.write(0x0120, &[PREOP], 0, 0, 1);
        assert_eq!(e.al_state(), (INIT, true), "the error is not acknowledged");
        e.write(0x0120, &[PREOP | 0x10], 0, 0, 1);
        assert_eq!(e.al_state(), (PREOP, false));
        e.write(0x0120, &[OP], 0, 0, 1);
        assert_eq!(e.al_state(), (PREOP, true));
        assert_eq!(e.al_code(), AL_INVALID_STATE_CHANGE);
    }
}
