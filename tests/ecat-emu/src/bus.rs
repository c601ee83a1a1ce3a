//! A line of emulated SubDevices and the EtherCAT frame as it passes through them
//! (ETG.1000.4 §5: datagrams, addressing modes, working counter).

use crate::esc::{Esc, Event, HOP_NS};

/// The EtherCAT EtherType.
pub const ETHERTYPE: u16 = 0x88A4;

/// Datagram commands (ETG.1000.4 table "EtherCAT command types").
mod cmd {
    pub const NOP: u8 = 0;
    pub const APRD: u8 = 1;
    pub const APWR: u8 = 2;
    pub const APRW: u8 = 3;
    pub const FPRD: u8 = 4;
    pub const FPWR: u8 = 5;
    pub const FPRW: u8 = 6;
    pub const BRD: u8 = 7;
    pub const BWR: u8 = 8;
    pub const BRW: u8 = 9;
    pub const LRD: u8 = 10;
    pub const LWR: u8 = 11;
    pub const LRW: u8 = 12;
    pub const ARMW: u8 = 13;
    pub const FRMW: u8 = 14;
}

/// Why a frame was not answered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FrameError {
    /// Not an EtherCAT frame (other EtherType or too short).
    NotEtherCat,
    /// A datagram's header or length runs past the frame.
    Truncated,
}

/// The SubDevices on the line, in bus order.
pub struct Bus {
    /// The SubDevices (the first is the one next to the MainDevice).
    pub escs: Vec<Esc>,
}

impl Bus {
    /// A bus of these SubDevices.
    pub fn new(escs: Vec<Esc>) -> Self {
        Self { escs }
    }

    /// Processes one Ethernet frame in place (as the SubDevices would on its way out and
    /// back) at emulator time `t` (ns); the answer goes back to the MainDevice.
    pub fn process(&mut self, frame: &mut [u8], t: u64) -> Result<(), FrameError> {
        if frame.len() < 16 || u16::from_be_bytes([frame[12], frame[13]]) != ETHERTYPE {
            return Err(FrameError::NotEtherCat);
        }
        let header = u16::from_le_bytes([frame[14], frame[15]]);
        if header >> 12 != 1 {
            return Err(FrameError::NotEtherCat);
        }
        let payload_len = usize::from(header & 0x07FF);
        let end = (16 + payload_len).min(frame.len());
        for (pos, e) in self.escs.iter_mut().enumerate() {
            e.advance(t + pos as u64 * HOP_NS);
        }
        let mut at = 16;
        loop {
            if at + 10 > end {
                return Err(FrameError::Truncated);
            }
            let len = usize::from(u16::from_le_bytes([frame[at + 6], frame[at + 7]]) & 0x07FF);
            let more = frame[at + 7] & 0x80 != 0;
            if at + 10 + len + 2 > end {
                return Err(FrameError::Truncated);
            }
            self.datagram(&mut frame[at..at + 10 + len + 2], t);
            at += 10 + len + 2;
            if !more {
                break;
            }
        }
        // The first SubDevice marks the frame as having passed (source address bit 1).
        frame[6] |= 0x02;
        Ok(())
    }

    fn datagram(&mut self, d: &mut [u8], t: u64) {
        let command = d[0];
        let n = d.len() - 12;
        let count = self.escs.len();
        let mut wkc = u16::from_le_bytes([d[10 + n], d[11 + n]]);
        for (pos, e) in self.escs.iter_mut().enumerate() {
            if !e.present {
                continue;
            }
            // The datagram passes this SubDevice after the hops before it.
            let t = t + pos as u64 * HOP_NS;
            let adp = u16::from_le_bytes([d[2], d[3]]);
            let ado = u16::from_le_bytes([d[4], d[5]]);
            let (data, _) = d[10..].split_at_mut(n);
            let bump = |d2: &mut [u8]| d2[2..4].copy_from_slice(&adp.wrapping_add(1).to_le_bytes());
            match command {
                cmd::APRD | cmd::APWR | cmd::APRW | cmd::ARMW => {
                    let me = adp == 0;
                    let rmw_write = command == cmd::ARMW && !me;
                    let c = if command == cmd::ARMW { if me { cmd::APRD } else { cmd::APWR } } else { command };
                    if me || rmw_write {
                        wkc = wkc.wrapping_add(Self::access(e, c, ado, data, t, pos, count, false));
                    }
                    bump(d);
                }
                cmd::FPRD | cmd::FPWR | cmd::FPRW | cmd::FRMW => {
                    let me = adp == e.station_address();
                    let c = if command == cmd::FRMW { if me { cmd::FPRD } else { cmd::FPWR } } else { command };
                    if me || command == cmd::FRMW {
                        wkc = wkc.wrapping_add(Self::access(e, c, ado, data, t, pos, count, false));
                    }
                }
                cmd::BRD | cmd::BWR | cmd::BRW => {
                    wkc = wkc.wrapping_add(Self::access(e, command, ado, data, t, pos, count, true));
                    bump(d);
                }
                cmd::LRD | cmd::LWR | cmd::LRW => {
                    let log = u32::from_le_bytes([d[2], d[3], d[4], d[5]]);
                    let (data, _) = d[10..].split_at_mut(n);
                    let (mut read, mut wrote) = (false, false);
                    for (off, phys, len, r, w) in e.fmmu_hits(log, n) {
                        if r && command != cmd::LWR {
                            let mut buf = vec![0u8; len];
                            e.read(phys as u16, &mut buf, t);
                            data[off..off + len].copy_from_slice(&buf);
                            read = true;
                        }
                        if w && command != cmd::LRD {
                            let bytes = data[off..off + len].to_vec();
                            e.write(phys as u16, &bytes, t, pos, count);
                            wrote = true;
                        }
                    }
                    wkc = wkc.wrapping_add(u16::from(read) + 2 * u16::from(wrote));
                }
                cmd::NOP => {}
                _ => {}
            }
        }
        d[10 + n..12 + n].copy_from_slice(&wkc.to_le_bytes());
    }

    /// A physical read, write or both on one SubDevice; returns the working counter it adds.
    #[allow(clippy::too_many_arguments)]
    fn access(e: &mut Esc, c: u8, ado: u16, data: &mut [u8], t: u64, pos: usize, count: usize, broadcast: bool) -> u16 {
        let reads = matches!(c, cmd::APRD | cmd::FPRD | cmd::BRD | cmd::APRW | cmd::FPRW | cmd::BRW);
        let writes = matches!(c, cmd::APWR | cmd::FPWR | cmd::BWR | cmd::APRW | cmd::FPRW | cmd::BRW);
        let written = data.to_vec();
        if reads {
            let mut buf = vec![0u8; data.len()];
            e.read(ado, &mut buf, t);
            if broadcast {
                // A broadcast read returns the OR of every SubDevice's data.
                for (d, b) in data.iter_mut().zip(buf) {
                    *d |= b;
                }
            } else {
                data.copy_from_slice(&buf);
            }
        }
        if writes {
            e.write(ado, &written, t, pos, count);
        }
        match (reads, writes) {
            (true, true) => 3,
            _ => 1,
        }
    }

    /// The events of every SubDevice since the last call, with their bus positions.
    pub fn take_events(&mut self) -> Vec<(usize, Event)> {
        let mut v = Vec::new();
        for (i, e) in self.escs.iter_mut().enumerate() {
            v.extend(e.take_events().into_iter().map(|x| (i, x)));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use zenarm_controller::config::DriveConfig;

    /// An EtherCAT frame with one datagram.
    fn frame(command: u8, adp: u16, ado: u16, data: &[u8]) -> Vec<u8> {
        let mut f = vec![0xFF; 6];
        f.extend_from_slice(&[0x10; 6]);
        f.extend_from_slice(&ETHERTYPE.to_be_bytes());
        let len = 10 + data.len() + 2;
        f.extend_from_slice(&((len as u16) | 0x1000).to_le_bytes());
        f.extend_from_slice(&[command, 0x01]);
        f.extend_from_slice(&adp.to_le_bytes());
        f.extend_from_slice(&ado.to_le_bytes());
        f.extend_from_slice(&(data.len() as u16).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(data);
        f.extend_from_slice(&[0, 0]);
        f
    }

    fn wkc(f: &[u8]) -> u16 {
        u16::from_le_bytes([f[f.len() - 2], f[f.len() - 1]])
    }

    #[test]
    fn addressing_and_the_working_counter_follow_the_datagram_rules() {
        let mut bus = crate::drives(3, &DriveConfig::default(), &[0.0; 3]);
        // A broadcast read counts every SubDevice.
        let mut f = frame(cmd::BRD, 0, 0x0000, &[0]);
        bus.process(&mut f, 0).unwrap();
        assert_eq!(wkc(&f), 3);
        assert_eq!(f[6] & 0x02, 0x02, "the source address marks a frame that passed");
        // Auto-increment write of the station address to the second SubDevice (position 1
        // is addressed as 0xFFFF, i.e. -1).
        let mut f = frame(cmd::APWR, 0xFFFF, 0x0010, &0x1001u16.to_le_bytes());
        bus.process(&mut f, 0).unwrap();
        assert_eq!(wkc(&f), 1);
        assert_eq!(bus.escs[1].station_address(), 0x1001);
        assert_eq!(bus.escs[0].station_address(), 0);
        // A configured-address read finds it, a wrong address finds nobody.
        let mut f = frame(cmd::FPRD, 0x1001, 0x0130, &[0, 0]);
        bus.process(&mut f, 0).unwrap();
        assert_eq!((wkc(&f), f[26]), (1, 0x01), "one answer: AL status INIT");
        let mut f = frame(cmd::FPRD, 0x2000, 0x0130, &[0, 0]);
        bus.process(&mut f, 0).unwrap();
        assert_eq!(wkc(&f), 0);
        // A dropped SubDevice neither answers nor counts.
        bus.escs[2].present = false;
        let mut f = frame(cmd::BRD, 0, 0x0000, &[0]);
        bus.process(&mut f, 0).unwrap();
        assert_eq!(wkc(&f), 2);
        // Not EtherCAT, or cut short: no answer.
        let mut f = frame(cmd::BRD, 0, 0, &[0]);
        f[12] = 0x08;
        assert_eq!(bus.process(&mut f, 0), Err(FrameError::NotEtherCat));
        let mut f = frame(cmd::BRD, 0, 0, &[0; 8]);
        f.truncate(20);
        assert!(bus.process(&mut f, 0).is_err());
    }

    /// Registers a hostile MainDevice aims at: station address, AL control and status, SII,
    /// FMMUs, sync managers, DC times and offsets, SYNC0, the mailboxes, the process data,
    /// and the top of the memory.
    const TARGETS: [u16; 20] = [
        0x0010, 0x0120, 0x0130, 0x0502, 0x0504, 0x0600, 0x060B, 0x0800, 0x0808, 0x0810, 0x0818, 0x0900, 0x0910, 0x0920,
        0x0928, 0x0981, 0x09A0, 0x1000, 0x1100, 0xFFF0,
    ];

    /// Data a hostile MainDevice writes: all ones, all zeros, extremes of every width, noise.
    fn hostile_data(r: &mut fastrand::Rng) -> Vec<u8> {
        let n = match r.u8(0..4) {
            0 => r.usize(0..4),
            1 => 8,
            2 => r.usize(0..300),
            _ => 128,
        };
        match r.u8(0..4) {
            0 => vec![0xFF; n],
            1 => vec![0x00; n],
            2 => (0..n).map(|i| if i % 2 == 0 { 0xFF } else { 0x7F }).collect(),
            _ => (0..n).map(|_| r.u8(..)).collect(),
        }
    }

    /// A frame of one to four datagrams with any command (unknown ones too), any address,
    /// hostile data, and now and then a header whose length lies or a cut.
    fn hostile_frame(r: &mut fastrand::Rng) -> Vec<u8> {
        let mut f = vec![0xFF; 6];
        f.extend_from_slice(&[0x10; 6]);
        f.extend_from_slice(&ETHERTYPE.to_be_bytes());
        f.extend_from_slice(&[0, 0]);
        let k = r.usize(1..5);
        for i in 0..k {
            let data = hostile_data(r);
            let adp = if r.bool() { r.u16(..) } else { [0, 0xFFFF, 0xFFFB, 0x1000, 0x1005][r.usize(0..5)] };
            let ado = if r.u8(0..4) == 0 { r.u16(..) } else { TARGETS[r.usize(0..TARGETS.len())] };
            f.extend_from_slice(&[r.u8(0..20), 0x01]);
            f.extend_from_slice(&adp.to_le_bytes());
            f.extend_from_slice(&ado.to_le_bytes());
            let more = if i + 1 < k { 0x8000 } else { 0 };
            let len = if r.u8(0..16) == 0 { r.u16(0..0x800) } else { data.len() as u16 };
            f.extend_from_slice(&((len & 0x07FF) | more).to_le_bytes());
            f.extend_from_slice(&[0, 0]);
            f.extend_from_slice(&data);
            f.extend_from_slice(&[0, 0]);
        }
        let payload = if r.u8(0..16) == 0 { r.u16(0..0x800) } else { (f.len() - 16) as u16 };
        f[14..16].copy_from_slice(&((payload & 0x07FF) | 0x1000).to_le_bytes());
        if r.u8(0..16) == 0 {
            let cut = r.usize(0..f.len());
            f.truncate(cut);
        }
        f
    }

    #[test]
    fn hostile_frames_get_an_answer_or_a_typed_refusal_and_the_bus_goes_on() {
        // 5 × 20 000 frames from seeded generators (the seed in the failure message), at
        // emulator times that run on by up to 10 ms a frame, from zero and from near the
        // top of the clock (where it wraps).
        for seed in 1..=5u64 {
            hostile_frames(seed, if seed % 2 == 0 { 0 } else { u64::MAX - 5_000_000_000 });
        }
    }

    fn hostile_frames(seed: u64, start: u64) {
        let mut r = fastrand::Rng::with_seed(seed);
        let mut bus = crate::drives(6, &DriveConfig::default(), &[0.0; 6]);
        let (mut answered, mut refused) = (0, 0);
        let mut t = start;
        for i in 0..20_000 {
            let mut f = hostile_frame(&mut r);
            let len = f.len();
            t = t.wrapping_add(r.u64(0..10_000_000));
            match bus.process(&mut f, t) {
                Ok(()) => answered += 1,
                Err(FrameError::NotEtherCat) => {
                    assert!(len < 16, "frame {i} (seed {seed}): an EtherCAT frame refused as not EtherCAT");
                    refused += 1;
                }
                Err(FrameError::Truncated) => refused += 1,
            }
            assert_eq!(f.len(), len, "frame {i} (seed {seed}): the answer has the frame's length");
        }
        assert!(answered > 10_000 && refused > 500, "seed {seed}: answered {answered}, refused {refused}");
        // The line still answers well-formed frames: every SubDevice present counts in a
        // broadcast read, and an unknown command is passed on without an answer.
        for e in &mut bus.escs {
            e.present = true;
        }
        let mut f = frame(cmd::BRD, 0, 0x0130, &[0, 0]);
        bus.process(&mut f, t).unwrap();
        assert_eq!(wkc(&f), 6);
        let mut f = frame(19, 0, 0x0130, &[0, 0]);
        bus.process(&mut f, t).unwrap();
        assert_eq!(wkc(&f), 0);
    }
}
