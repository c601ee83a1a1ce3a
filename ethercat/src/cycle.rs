//! One process-data cycle per control cycle, and beside it at most one step of the two
//! things the bus does besides: naming the SubDevice behind a fault (its AL status code,
//! read in a datagram of its own) and a reset (AL errors acknowledged, the SubDevices back
//! to OP, the drives' fault bits cleared). Each is a state machine advanced one bounded step
//! per cycle — at most two frames, each waited for at most [`CYCLE_WAIT`] of the period —
//! so nothing the bus does holds up the control thread (`Controller::step` never blocks).

use std::f64::consts::TAU;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ethercrab::{Command, MainDevice, RegisterAddress, SubDeviceState};

use crate::bus::*;
use crate::link::socket::thread_cpu_ns;
use crate::master::Master;

/// The datagram a cycle sends beside its process data.
#[derive(Debug, Clone, Copy)]
enum Extra {
    /// Read the AL status code (0x0134) of this SubDevice.
    ReadCode(usize),
    /// Acknowledge its AL error and request OP (AL control 0x0120 = OP | acknowledge).
    Acknowledge(usize),
}

async fn extra(md: &MainDevice<'_>, address: u16, x: Extra) -> Result<u16, ethercrab::error::Error> {
    match x {
        Extra::ReadCode(_) => Command::fprd(address, RegisterAddress::AlStatusCode.into()).receive::<u16>(md).await,
        Extra::Acknowledge(_) => {
            Command::fpwr(address, RegisterAddress::AlControl.into()).send_receive::<u16>(md, 0x0018u16).await
        }
    }
}

impl Master {
    /// One process-data cycle of `dt` seconds: outputs from the axes' commands, the frame,
    /// inputs into the axes; then at most one step of naming a fault or of a reset. A
    /// failure latches a [`BusFault`]. Takes at most two frames, each waited for at most
    /// [`CYCLE_WAIT`] of the period.
    pub fn cycle(&mut self, dt: f64) {
        let t = Instant::now();
        let cpu = thread_cpu_ns();
        let k = f64::from(self.opts.increments) / TAU;
        let mode = self.opts.mode;
        // A latched bus fault, a SubDevice being named and a reset in progress cut every
        // drive's power until they end.
        let healthy = self.fault.is_none() && self.naming.is_none() && !self.recovery.running();
        for (a, sd) in self.axes.iter_mut().zip(self.group.iter(self.md)) {
            let power = a.power && healthy;
            let cw = a.controlword(power);
            // CSP target: integrates the velocity while enabled, follows the actual otherwise.
            if a.enabled() && power && a.tracking {
                a.target += a.velocity * dt * k;
            } else {
                a.target = a.position as f64;
                a.tracking = a.enabled() && power;
            }
            let mut o = sd.outputs_raw_mut();
            o[0..2].copy_from_slice(&cw.to_le_bytes());
            o[2] = mode.code() as u8;
            o[3..7].copy_from_slice(&(a.target.round() as i64 as i32).to_le_bytes());
            let v = if a.enabled() && power { (a.velocity * k).round() as i32 } else { 0 };
            o[7..11].copy_from_slice(&v.to_le_bytes());
        }
        // The cycle waits for its frame at most CYCLE_WAIT of the period: a lost frame
        // costs the control loop that, not a PDU timeout of several periods (which held the
        // robot's set-points still for 5 ms: 0.13 mm on the thesis circle).
        let wait = Duration::from_nanos((self.opts.period_ns as f64 * CYCLE_WAIT) as u64).min(PDU_TIMEOUT);
        let deadline = t + wait;
        let r = self.link.run(self.group.tx_rx_dc(self.md), deadline);
        let r = r.unwrap_or(Err(ethercrab::error::Error::Timeout(ethercrab::error::TimeoutError::Pdu)));
        let rt = t.elapsed().as_secs_f64() * 1e6;
        self.stats.cycles += 1;
        self.stats.last_round_trip_us = rt;
        if self.stats.round_trips_us.len() >= ROUND_TRIPS_KEPT {
            self.stats.round_trips_us.drain(..ROUND_TRIPS_KEPT / 2);
        }
        self.stats.round_trips_us.push(rt);
        self.monitor.cycles.store(self.stats.cycles, Ordering::Relaxed);
        let answered = match r {
            Ok(resp) => {
                self.lost_in_row = 0;
                let m = &self.monitor;
                let ns = (rt * 1e3) as u64;
                let offset = u64::try_from(resp.extra.cycle_start_offset.as_nanos()).unwrap_or(0);
                let (phase, trim) = sync0_lock(offset, self.opts.period_ns);
                self.phase_avg += (phase as f64 - self.phase_avg) * PHASE_GAIN;
                m.sync0_phase_ns.store(self.phase_avg as i64, Ordering::Relaxed);
                m.trim_ns.store(trim, Ordering::Relaxed);
                m.last_round_trip_ns.store(ns, Ordering::Relaxed);
                m.max_round_trip_ns.fetch_max(ns, Ordering::Relaxed);
                if resp.subdevice_states.len() == self.states.len() {
                    self.states.copy_from_slice(&resp.subdevice_states);
                }
                for (a, sd) in self.axes.iter_mut().zip(self.group.iter(self.md)) {
                    let io = sd.io_raw();
                    let i = io.inputs();
                    if i.len() < IN_LEN {
                        continue;
                    }
                    let raw = i32::from_le_bytes([i[3], i[4], i[5], i[6]]);
                    a.statusword = u16::from_le_bytes([i[0], i[1]]);
                    a.error_code = u16::from_le_bytes([i[11], i[12]]);
                    a.digital_inputs = u32::from_le_bytes([i[13], i[14], i[15], i[16]]);
                    a.position = match a.last_raw {
                        Some(p) => a.position + i64::from(raw.wrapping_sub(p)),
                        None => i64::from(raw),
                    };
                    a.last_raw = Some(raw);
                    a.valid = true;
                }
                Some(resp.working_counter)
            }
            Err(_) => {
                self.stats.lost += 1;
                self.lost_in_row += 1;
                let m = &self.monitor;
                m.lost.store(self.stats.lost, Ordering::Relaxed);
                m.longest_loss.fetch_max(u64::from(self.lost_in_row), Ordering::Relaxed);
                None
            }
        };
        let step = if self.recovery.running() { self.recovery_step(answered) } else { self.supervise(answered) };
        if let Some(x) = step {
            let address = match x {
                Extra::ReadCode(i) | Extra::Acknowledge(i) => self.addresses.get(i).copied().unwrap_or(0),
            };
            let res = self.link.run(extra(self.md, address, x), deadline);
            let res = res.unwrap_or(Err(ethercrab::error::Error::Timeout(ethercrab::error::TimeoutError::Pdu)));
            self.took(x, res);
        }
        let m = &self.monitor;
        m.link_cpu_ns.fetch_add(thread_cpu_ns().saturating_sub(cpu), Ordering::Relaxed);
        let took = t.elapsed().as_nanos() as u64;
        if m.max_cycle_ns.fetch_max(took, Ordering::Relaxed) < took {
            m.max_cycle_at.store(self.stats.cycles, Ordering::Relaxed);
        }
        if took > self.opts.period_ns {
            m.slow_cycles.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// What the cycle frame says, outside a reset: a SubDevice that did not answer its AL
    /// status read is missing; one outside OP is named (its code read, [`Naming`]); a wrong
    /// working counter with every SubDevice in OP blames nobody; ten lost frames in a row
    /// are a fault of their own. Returns the datagram to send beside.
    fn supervise(&mut self, answered: Option<u16>) -> Option<Extra> {
        if self.fault.is_some() {
            return None;
        }
        if let Some(n) = self.naming {
            return Some(Extra::ReadCode(n.index));
        }
        let Some(wkc) = answered else {
            if self.lost_in_row >= MAX_LOST_FRAMES {
                self.fault = Some(BusFault::FramesLost { count: self.lost_in_row });
            }
            return None;
        };
        let want = 3 * self.axes.len() as u16;
        if let Some(i) = self.states.iter().position(|s| *s == SubDeviceState::None) {
            // In an answered frame, a status read nobody answered: the SubDevice is gone.
            self.fault = Some(BusFault::Missing { drive: i + 1 });
        } else if let Some(i) = self.states.iter().position(|s| *s != SubDeviceState::Op) {
            self.naming = Some(Naming { index: i, attempts: 0 });
            return Some(Extra::ReadCode(i));
        } else if wkc != want {
            self.fault = Some(BusFault::WorkingCounter { got: wkc, want });
        }
        None
    }

    /// One step of a reset; returns the datagram to send beside.
    fn recovery_step(&mut self, answered: Option<u16>) -> Option<Extra> {
        let first_out = self.states.iter().position(|s| *s != SubDeviceState::Op);
        match self.recovery {
            Recovery::Acknowledge { next } => {
                match (next..self.states.len()).find(|&i| self.states[i] != SubDeviceState::Op) {
                    Some(i) => {
                        self.recovery = Recovery::Acknowledge { next: i + 1 };
                        Some(Extra::Acknowledge(i))
                    }
                    None => {
                        self.recovery = Recovery::WaitOp { cycles: 0, code: 0 };
                        None
                    }
                }
            }
            Recovery::WaitOp { cycles, code } => {
                if answered.is_some() && first_out.is_none() {
                    self.recovery = Recovery::ResetDrives { cycles: 0 };
                    return None;
                }
                if cycles + 1 >= RECOVERY_CYCLES {
                    let f = self.blame(answered, code);
                    self.fail(f);
                    return None;
                }
                self.recovery = Recovery::WaitOp { cycles: cycles + 1, code };
                let i = first_out?;
                Some(if cycles % ACK_EVERY == 0 { Extra::Acknowledge(i) } else { Extra::ReadCode(i) })
            }
            Recovery::ResetDrives { cycles } => {
                if answered.is_some() && first_out.is_some() {
                    let f = self.blame(answered, 0);
                    self.fail(f);
                    return None;
                }
                let faulted = self.axes.iter().any(AxisData::faulted);
                if answered.is_some() && !faulted {
                    self.fault = None;
                    self.naming = None;
                    self.lost_in_row = 0;
                    self.recovery = Recovery::Idle;
                    return None;
                }
                if cycles + 1 >= RECOVERY_CYCLES {
                    let f = if answered.is_some() { None } else { self.blame(answered, 0) };
                    self.fail(f);
                    return None;
                }
                for a in &mut self.axes {
                    a.reset = a.faulted();
                }
                self.recovery = Recovery::ResetDrives { cycles: cycles + 1 };
                None
            }
            Recovery::Idle | Recovery::Failed(_) => None,
        }
    }

    /// The fault the bus is in now, from the last cycle: frames lost, a SubDevice missing
    /// or out of OP (with `code`, its AL status code if read), a working counter that does
    /// not fit — or none.
    fn blame(&self, answered: Option<u16>, code: u16) -> Option<BusFault> {
        let Some(wkc) = answered else {
            return Some(BusFault::FramesLost { count: self.lost_in_row.max(1) });
        };
        if let Some(i) = self.states.iter().position(|s| *s == SubDeviceState::None) {
            return Some(BusFault::Missing { drive: i + 1 });
        }
        if let Some(i) = self.states.iter().position(|s| *s != SubDeviceState::Op) {
            return Some(BusFault::LeftOp { drive: i + 1, code });
        }
        let want = 3 * self.axes.len() as u16;
        (wkc != want).then_some(BusFault::WorkingCounter { got: wkc, want })
    }

    fn fail(&mut self, f: Option<BusFault>) {
        self.fault = f;
        self.naming = None;
        for a in &mut self.axes {
            a.reset = false;
        }
        self.recovery = Recovery::Failed(f);
    }

    /// The answer to the cycle's datagram beside the process data.
    fn took(&mut self, x: Extra, res: Result<u16, ethercrab::error::Error>) {
        match (x, self.recovery) {
            (Extra::ReadCode(_), Recovery::WaitOp { cycles, .. }) => {
                if let Ok(code) = res {
                    self.recovery = Recovery::WaitOp { cycles, code };
                }
            }
            (Extra::ReadCode(i), _) => {
                let Some(n) = self.naming else { return };
                match res {
                    Ok(code) => {
                        self.fault = Some(BusFault::LeftOp { drive: i + 1, code });
                        self.naming = None;
                    }
                    Err(_) if n.attempts + 1 >= STATUS_ATTEMPTS => {
                        self.fault = Some(BusFault::LeftOp { drive: i + 1, code: 0 });
                        self.naming = None;
                    }
                    Err(_) => self.naming = Some(Naming { attempts: n.attempts + 1, ..n }),
                }
            }
            (Extra::Acknowledge(_), _) => {}
        }
    }

    /// Starts a reset (nothing happens if one runs): the SubDevices not in OP are asked
    /// back (errors acknowledged), then the faulted drives get fault-reset edges — one
    /// step per [`Master::cycle`]. [`Master::reset_progress`] tells how it goes.
    pub fn request_reset(&mut self) {
        if self.recovery.running() {
            return;
        }
        let bus = self.fault.is_some() || self.naming.is_some() || self.states.iter().any(|s| *s != SubDeviceState::Op);
        self.recovery = if bus {
            self.naming = None;
            Recovery::Acknowledge { next: 0 }
        } else if self.axes.iter().any(AxisData::faulted) {
            Recovery::ResetDrives { cycles: 0 }
        } else {
            Recovery::Idle
        };
    }

    /// How the last reset stands for drive `axis` (from 0): pending while it runs; refused
    /// when the fault it left names this drive (a bus-wide one: the first drive), or this
    /// drive is still faulted; cleared otherwise.
    pub fn reset_progress(&self, axis: usize) -> Progress {
        if self.recovery.running() {
            return Progress::Pending;
        }
        let names = |f: &BusFault| f.drive().map_or(axis == 0, |d| d == axis + 1);
        let faulted = self.axes.get(axis).is_some_and(AxisData::faulted);
        if self.fault.as_ref().is_some_and(names) || faulted { Progress::Refused } else { Progress::Cleared }
    }

    /// Where the last reset stands.
    pub fn recovery(&self) -> Recovery {
        self.recovery
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use zenarm_controller::config::DriveConfig;
    use zenarm_ecat_emu::cia402::{Cia402, State};

    /// The MainDevice's side of the state machine against the emulated drive's: one cycle
    /// of controlword out, statusword back.
    fn cycle(a: &mut AxisData, d: &mut Cia402) {
        d.controlword = a.controlword(a.power);
        d.step(1e-3, true);
        a.statusword = d.statusword();
    }

    #[test]
    fn the_controlword_sequence_enables_disables_and_resets_a_cia402_drive() {
        let mut d = Cia402::new(&DriveConfig::default(), 0.0, 0);
        let mut a = AxisData::default();
        d.step(1e-3, true);
        a.statusword = d.statusword();
        a.power = true;
        for _ in 0..200 {
            cycle(&mut a, &mut d);
        }
        assert_eq!(d.state(), State::OperationEnabled);
        assert!(a.enabled(), "statusword {:#06x}", a.statusword);
        a.power = false;
        cycle(&mut a, &mut d);
        assert_eq!(d.state(), State::ReadyToSwitchOn, "power off: shutdown, not a fault");
        assert!(!a.enabled());
        // A fault holds; the reset edge clears it once the cause is gone, then power again.
        d.inject = Some(0x2310);
        a.power = true;
        cycle(&mut a, &mut d);
        assert!(a.faulted());
        d.inject = None;
        for _ in 0..3 {
            cycle(&mut a, &mut d);
        }
        assert!(a.faulted(), "no reset asked: the fault stays");
        a.reset = true;
        for _ in 0..4 {
            cycle(&mut a, &mut d);
        }
        assert!(!a.faulted(), "statusword {:#06x}", a.statusword);
        for _ in 0..200 {
            cycle(&mut a, &mut d);
        }
        assert!(a.enabled());
    }
}
