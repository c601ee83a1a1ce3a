//! An emulated line of CiA 402 SubDevices (`zenarm-ecat-emu`) behind the MainDevice's
//! [`Wire`] in the same process: a frame sent is processed by the line at once and its
//! answer comes back after a round trip — or late, twice, or never, as a test asks. No
//! socket, no root: the master's cycle, naming and reset against the emulated drives.

#![allow(dead_code)] // each test binary uses part of it

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_ecat_emu::Bus;
use zenarm_ethercat::Wire;

/// What the line does to answers (each a probability per frame, from a seeded generator).
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults {
    /// Answer never comes.
    pub drop: f64,
    /// Answer comes `late_by` after its round trip.
    pub late: f64,
    /// How late a late answer is.
    pub late_by: Duration,
    /// Answer comes twice.
    pub duplicate: f64,
}

/// The line and the answers on their way back.
pub struct Line {
    /// The emulated SubDevices.
    pub bus: Bus,
    /// Round trip of an answer.
    pub round_trip: Duration,
    /// Faults on the way back.
    pub faults: Faults,
    /// Frames sent so far.
    pub frames: u64,
    t0: Instant,
    queue: VecDeque<(Instant, Vec<u8>)>,
    rng: fastrand::Rng,
}

/// The MainDevice's end of an emulated line; clones share the line.
#[derive(Clone)]
pub struct EmuWire(pub Arc<Mutex<Line>>);

impl EmuWire {
    /// A line of `count` emulated drives of the default configuration, their motors at
    /// the RX60's ready pose, answering after `round_trip`.
    pub fn new(count: usize, round_trip: Duration) -> Self {
        let cfg = zenarm_controller::sim::config_for("rx60", ControllerConfig::default());
        let d = &cfg.drive;
        let start = zenarm_kinematics::model::presets::ready("rx60").unwrap_or([0.0; 6]);
        let mut motor = [0.0; 6];
        for k in 0..5 {
            motor[k] = d.gear_ratios[k] * start[k];
        }
        motor[5] = d.gear_ratios[5] * (start[5] + d.coupling_5_6 * start[4]);
        let bus = zenarm_ecat_emu::drives(count, d, &motor);
        Self(Arc::new(Mutex::new(Line {
            bus,
            round_trip,
            faults: Faults::default(),
            frames: 0,
            t0: Instant::now(),
            queue: VecDeque::new(),
            rng: fastrand::Rng::with_seed(0xECA7_11AE),
        })))
    }

    /// The line, to inject faults or read the drives.
    pub fn line(&self) -> MutexGuard<'_, Line> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A boxed clone for `Master::open_with`.
    pub fn boxed(&self) -> Box<dyn Wire> {
        Box::new(self.clone())
    }
}

impl Wire for EmuWire {
    fn send(&mut self, frame: &[u8]) -> io::Result<()> {
        let mut l = self.line();
        l.frames += 1;
        let mut f = frame.to_vec();
        let t = l.t0.elapsed().as_nanos() as u64;
        if l.bus.process(&mut f, t).is_err() {
            return Ok(()); // not for the SubDevices: nothing comes back
        }
        let now = Instant::now();
        let Faults { drop, late, late_by, duplicate } = l.faults;
        let rt = l.round_trip;
        if l.rng.f64() < drop {
            return Ok(());
        }
        let at = if l.rng.f64() < late { now + rt + late_by } else { now + rt };
        if l.rng.f64() < duplicate {
            l.queue.push_back((at, f.clone()));
        }
        l.queue.push_back((at, f));
        l.queue.make_contiguous().sort_by_key(|(t, _)| *t);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<Option<usize>> {
        let end = Instant::now() + timeout;
        loop {
            let next = {
                let mut l = self.line();
                let now = Instant::now();
                match l.queue.front() {
                    Some((at, _)) if *at <= now => {
                        let Some((_, f)) = l.queue.pop_front() else { return Ok(None) };
                        let n = f.len().min(buf.len());
                        buf[..n].copy_from_slice(&f[..n]);
                        return Ok(Some(n));
                    }
                    Some((at, _)) => Some(*at),
                    None => None,
                }
            };
            let now = Instant::now();
            if now >= end {
                return Ok(None);
            }
            let until = next.map_or(end, |at| at.min(end));
            std::thread::sleep(until.saturating_duration_since(now));
        }
    }
}
