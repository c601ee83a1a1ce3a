//! The control loop: the controller core in its fixed-rate thread, fed through channels it
//! polls without blocking. One [`ControlLoop::cycle`] per period: the safety inputs (only
//! when a message arrived — the heartbeat is timed from arrival), the lease deadline, the
//! commands, the client's joint stream, the remote-IK pipeline through the feed hold, the
//! core's step, and the snapshot for the node.
//!
//! Pure: no zenoh — channels in, a snapshot out; unit-tested below on a simulated arm.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc;

use tokio::sync::oneshot;
use zenarm_controller::controller::{Controller, ResetOutcome, STOP_LOG_LEN};
use zenarm_controller::drive::Drive;
use zenarm_controller::error::CommandError;
use zenarm_controller::feed::{FeedHold, FeedStep};
use zenarm_controller::group::GroupState;
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::safety::{Mode, StopCause};
use zenarm_wire::msg::{PipelineStats, ReplyCode};

use super::shared::Shared;

/// A command for the control thread.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Cmd {
    Power(bool),
    Home,
    Reset,
    Mode(Mode),
    MoveJoint([f64; 6], f64),
    Stop,
    /// The client's pose or set-point stream is over and holds its last point: back to
    /// standby on it, without a stop (a jog released).
    EndStream,
    /// Feed hold of the running path: pause (`0`) or resume (`1`).
    Feed(f64),
    /// Decelerate along the path, then end the motion (a controlled stop on the path).
    Abort,
}

/// A joint set-point of the client stream for the control thread: the halt count at its
/// arrival (set-points from before the latest halt are dropped), the joints, and whether it
/// is the stream's last (held in standby, without a stop, once it is the target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StreamPoint {
    pub halts: u64,
    pub q: [f64; 6],
    pub end: bool,
}

/// The control thread's refusal of a command: its reply code and words.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Refused {
    pub code: ReplyCode,
    pub message: String,
}

impl Refused {
    /// A refusal (`refused`) in these words.
    pub fn words(message: impl Into<String>) -> Self {
        Self { code: ReplyCode::Refused, message: message.into() }
    }
}

impl From<CommandError> for Refused {
    /// The core's error with its code: a bound exceeded is `too-large` (as for every
    /// verb, docs/protocol.md), anything else `refused`.
    fn from(e: CommandError) -> Self {
        let code = match e {
            CommandError::TooLong { .. } => ReplyCode::TooLarge,
            _ => ReplyCode::Refused,
        };
        Self { code, message: e.to_string() }
    }
}

/// What the control thread answers a command.
pub(crate) type Answer = Result<(), Refused>;

/// A command, when it arrived (monotonic ns), and where its answer goes.
pub(crate) struct Request {
    pub cmd: Cmd,
    pub at_ns: u64,
    pub reply: oneshot::Sender<Answer>,
}

/// Commands queued for the control thread, at most: a full queue answers `busy` at once.
pub const CONTROL_QUEUE: usize = 64;

/// Messages of the remote-IK pipeline to the control thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pipe {
    /// A Cartesian motion starts (its id, and when the command that asked it arrived).
    Start(u64, u64),
    /// One joint set-point, one control period after the previous at full feed.
    Point(u64, [f64; 6]),
    /// The motion's last point was sent: stop on it.
    End(u64),
    /// The producer gave up (no answer in time, a pose without a solution, a solution
    /// refused by the check): once the points before it are used, stop with this cause.
    Fail(u64, StopCause),
}

/// Commands taken per cycle, at most (more wait for the next cycle).
const COMMANDS_PER_CYCLE: usize = 8;

/// A path in position holds its last point until the joints settle on it, at most this long.
const SETTLE_NS: u64 = 300_000_000;

/// The control loop's state between cycles.
pub(crate) struct ControlLoop<D: Drive> {
    c: Controller<D>,
    shared: Arc<Shared>,
    commands: mpsc::Receiver<Request>,
    pipe: mpsc::Receiver<Pipe>,
    stream: mpsc::Receiver<StreamPoint>,
    feed: FeedHold,
    active: Option<u64>,
    stats: PipelineStats,
    halts: u64,
    halted: bool,
    aborting: bool,
    settle: Option<u64>,
    cycles: u64,
    /// Snapshots are handed out every this many cycles (every ~10 ms).
    publish_every: u64,
    inputs_seen: u64,
    /// The answer of a reset that waits for its drives (fieldbus cycles), sent when the
    /// core has its outcome.
    pending_reset: Option<oneshot::Sender<Answer>>,
    /// `stop` requests taken so far (`Shared::stops`).
    stops_seen: u64,
    /// The arrival of the newest stop taken (monotonic ns): motion that arrived before it
    /// does not start.
    stopped_at: u64,
}

impl<D: Drive> ControlLoop<D> {
    pub fn new(
        c: Controller<D>,
        shared: Arc<Shared>,
        commands: mpsc::Receiver<Request>,
        pipe: mpsc::Receiver<Pipe>,
        stream: mpsc::Receiver<StreamPoint>,
    ) -> Self {
        let cfg = c.config();
        let period = cfg.period_ns;
        let feed = FeedHold::new(period as f64 * 1e-9, cfg.acceleration_deg_s2.map(f64::to_radians));
        Self {
            c,
            shared,
            commands,
            pipe,
            stream,
            feed,
            active: None,
            stats: PipelineStats::default(),
            halts: 0,
            halted: true,
            aborting: false,
            settle: None,
            cycles: 0,
            publish_every: (10_000_000 / period).max(1),
            inputs_seen: 0,
            pending_reset: None,
            stops_seen: 0,
            stopped_at: 0,
        }
    }

    /// The core (tests).
    #[cfg(test)]
    pub fn core(&self) -> &Controller<D> {
        &self.c
    }

    /// Counts a halt when the group has just entered a stop, error stop or power-off.
    fn note_halt(&mut self) {
        let now = matches!(self.c.group_state(), GroupState::Stopping | GroupState::ErrorStop | GroupState::Disabled);
        if now && !self.halted {
            self.halts += 1;
            self.shared.halts.store(self.halts, Ordering::Release);
        }
        self.halted = now;
    }

    /// One cycle: `t` is the controller's time (ns), `mono_ns` the monotonic clock of the
    /// cycle's deadline (the clock of arrivals and of the lease).
    pub fn cycle(&mut self, t: u64, mono_ns: u64) {
        // The safety inputs, as of their arrival — only when a new message came: silence
        // is the core's `safety-io-silent` after its timeout.
        // Every report counts: the worst of those since the last cycle (an unsafe one
        // followed by a clear one in the same cycle still stops the robot).
        if let Some((inputs, arrival_ns, count)) = self.shared.take_inputs(self.inputs_seen) {
            self.inputs_seen = count;
            let at = t.saturating_sub(mono_ns.saturating_sub(arrival_ns));
            self.c.set_safety_inputs(inputs, at);
        }
        // The lease: its deadline is checked every cycle.
        if self.shared.lease_deadline.lapse(mono_ns) {
            self.c.external_stop(StopCause::LeaseExpired, t);
        }
        // Stops first: anyone's (a flag, read every cycle) and the node's own.
        let stops = self.shared.stops.load(Ordering::Acquire);
        if stops != self.stops_seen {
            self.stops_seen = stops;
            self.stopped_at = self.shared.stop_arrival.load(Ordering::Acquire);
            let _ = self.c.stop(t);
        }
        if let Some(cause) = self.shared.external.try_lock().ok().and_then(|mut g| g.take()) {
            self.c.external_stop(cause, t);
        }
        self.commands(t);
        self.note_halt();
        if matches!(self.c.group_state(), GroupState::Stopping | GroupState::ErrorStop | GroupState::Disabled) {
            if let Some(id) = self.active.take() {
                self.shared.ended.fetch_max(id, Ordering::Relaxed);
            }
        }
        // The client's joint stream: the newest set-point of this cycle, if any (those that
        // arrived before the latest halt are dropped); the stream's last is held at once, its
        // target reached by the interpolation in standby.
        let mut newest = None;
        while let Ok(p) = self.stream.try_recv() {
            if p.halts == self.halts {
                newest = Some(p);
            }
        }
        if let Some(p) = newest {
            if self.c.stream_setpoint(&p.q, None, SetpointSource::Client, t).is_ok() && p.end {
                let _ = self.c.finish_stream(SetpointSource::Client);
            }
        }
        self.pipeline(t);
        self.c.step(t);
        if let Some(res) = self.c.take_reset_result() {
            if let Some(reply) = self.pending_reset.take() {
                let _ = reply.send(res.map_err(Refused::from));
            }
        }
        self.note_halt();
        self.cycles += 1;
        if self.cycles % self.publish_every == 0 {
            self.publish();
        }
    }

    fn commands(&mut self, t: u64) {
        for _ in 0..COMMANDS_PER_CYCLE {
            let Ok(r) = self.commands.try_recv() else { break };
            // Motion that arrived before the newest stop does not start after it.
            let motion = matches!(r.cmd, Cmd::Home | Cmd::MoveJoint(..) | Cmd::Feed(_));
            if motion && r.at_ns <= self.stopped_at {
                let _ = r.reply.send(Err(Refused::words("a stop arrived after this command: it does not start")));
                continue;
            }
            let c = &mut self.c;
            let res = match r.cmd {
                Cmd::Power(on) => c.power(on, t).map_err(Refused::from),
                Cmd::Home => c.home(t).map_err(Refused::from),
                Cmd::Reset => match c.reset(t) {
                    Ok(ResetOutcome::Done) => Ok(()),
                    Ok(ResetOutcome::Pending) => {
                        // Answered when the drives have cleared (or refused), a few cycles on.
                        self.pending_reset = Some(r.reply);
                        continue;
                    }
                    Err(e) => Err(Refused::from(e)),
                },
                Cmd::Mode(m) => c.set_mode(m, t).map_err(Refused::from),
                Cmd::MoveJoint(q, f) => c.move_joints(&q, f, t).map_err(Refused::from),
                Cmd::Stop => c.stop(t).map_err(Refused::from),
                Cmd::EndStream => c.finish_stream(SetpointSource::Client).map_err(Refused::from),
                Cmd::Feed(rate) if self.active.is_some() => {
                    self.feed.set_target(rate);
                    Ok(())
                }
                Cmd::Abort if self.active.is_some() => {
                    self.feed.set_target(0.0);
                    self.aborting = true;
                    Ok(())
                }
                Cmd::Feed(_) | Cmd::Abort => {
                    Err(Refused::words("no path is running (pause, resume and abort act on move_linear and programs)"))
                }
            };
            // A halt is counted before the command is answered: a set-point handled after
            // the answer carries the new count.
            self.note_halt();
            let _ = r.reply.send(res);
        }
    }

    /// The remote-IK pipeline: its set-points through the feed hold while its motion is
    /// active; between motions, the next one's start.
    fn pipeline(&mut self, t: u64) {
        if self.active.is_none() {
            // Between motions: the next one's start (older ids' leftovers are dropped).
            while let Ok(m) = self.pipe.try_recv() {
                let Pipe::Start(id, at_ns) = m else { continue };
                // A path whose command arrived before the newest stop does not start.
                if self.c.group_state() == GroupState::Standby && at_ns > self.stopped_at {
                    self.active = Some(id);
                    self.feed.reset();
                    self.aborting = false;
                    self.settle = None;
                    self.stats.motions += 1;
                    self.stats.motion_id = id;
                    self.stats.motion_points = 0;
                } else {
                    self.shared.ended.fetch_max(id, Ordering::Relaxed); // not started: its producer stops
                }
                break;
            }
        }
        let Some(id) = self.active else { return };
        let mut fail = None;
        let before = self.feed.passed();
        let pipe = &self.pipe;
        let step = self.feed.step(|| {
            loop {
                match pipe.try_recv() {
                    Ok(Pipe::Point(p, q)) if p == id => return Ok(q),
                    Ok(Pipe::End(p)) if p == id => return Err(true),
                    Ok(Pipe::Fail(p, cause)) if p == id => {
                        fail = Some(cause);
                        return Err(false);
                    }
                    Ok(_) => continue, // a stale message of an ended motion
                    Err(_) => return Err(false),
                }
            }
        });
        self.stats.points += self.feed.passed() - before;
        self.stats.motion_points = self.feed.passed();
        self.stats.held = self.feed.held();
        let mut end = false;
        if let Some(cause) = fail {
            // The producer gave up: the points before it were used.
            self.c.external_stop(cause, t);
            end = true;
        } else {
            match step {
                FeedStep::Setpoint(q, ff) => {
                    if self.c.stream_setpoint(&q, Some(&ff), SetpointSource::IkPipeline, t).is_err() {
                        end = true;
                    }
                }
                // No set-point: the core's IK-pipeline watchdog stops the robot in time.
                FeedStep::Starved => {
                    if self.feed.passed() > 0 {
                        self.stats.starved_cycles += 1;
                    }
                }
                FeedStep::Done => {
                    // In position: hold the last point until the joints have settled on it
                    // (or 300 ms), then end on it (no latch).
                    let q = self.feed.last().unwrap_or_else(|| self.c.joints());
                    let until = *self.settle.get_or_insert(t + SETTLE_NS);
                    let here = self.c.joints();
                    let off = q.iter().zip(&here).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    if off < 2e-5 || t >= until {
                        // The path's end, held: standby on it (a finished path is not a stop).
                        if self.c.finish_stream(SetpointSource::IkPipeline).is_err() {
                            let _ = self.c.stop(t);
                        }
                        end = true;
                    } else if self.c.stream_setpoint(&q, Some(&[0.0; 6]), SetpointSource::IkPipeline, t).is_err() {
                        end = true;
                    }
                }
            }
        }
        if self.aborting && self.feed.held() {
            let _ = self.c.stop(t); // at rest on the path
            end = true;
        }
        if end {
            self.active = None;
            self.aborting = false;
            self.settle = None;
            self.stats.held = false;
            self.shared.ended.fetch_max(id, Ordering::Relaxed);
        }
    }

    /// Hands the snapshot to the node. Written in place: after the first time, no
    /// allocation in this thread (the stop log is bounded to [`STOP_LOG_LEN`] entries).
    fn publish(&mut self) {
        let Ok(mut g) = self.shared.snapshot.try_lock() else { return };
        match g.as_mut() {
            Some((s, log, p)) => {
                *s = self.c.snapshot();
                log.clear();
                log.extend(self.c.stop_log().copied());
                *p = self.stats;
            }
            None => {
                let mut log = Vec::with_capacity(STOP_LOG_LEN);
                log.extend(self.c.stop_log().copied());
                *g = Some((self.c.snapshot(), log, self.stats));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use zenarm_controller::config::ControllerConfig;
    use zenarm_controller::drive::SimDrive;
    use zenarm_controller::safety::SafetyInputs;
    use zenarm_controller::sim;

    use super::super::lease::Lease;
    use super::*;

    const P: u64 = 1_000_000;

    struct Rig {
        l: ControlLoop<SimDrive>,
        shared: Arc<Shared>,
        cmd: mpsc::Sender<Request>,
        _pipe: mpsc::SyncSender<Pipe>,
        _stream: mpsc::SyncSender<StreamPoint>,
        t: u64,
    }

    impl Rig {
        fn new() -> Self {
            let shared = Arc::new(Shared::new());
            let (cmd, rx) = mpsc::channel();
            let (pipe, prx) = mpsc::sync_channel(16);
            let (stream, srx) = mpsc::sync_channel(16);
            let c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS).unwrap();
            let l = ControlLoop::new(c, shared.clone(), rx, prx, srx);
            Self { l, shared, cmd, _pipe: pipe, _stream: stream, t: 0 }
        }

        /// One cycle; the safety I/O publishes all clear this cycle when `io`.
        fn tick(&mut self, io: bool) {
            self.t += P;
            if io {
                self.shared.set_inputs(SafetyInputs::all_clear(), self.t);
            }
            self.l.cycle(self.t, self.t);
        }

        fn send(&mut self, cmd: Cmd) -> Answer {
            self.send_io(cmd, true)
        }

        fn send_io(&mut self, cmd: Cmd, io: bool) -> Answer {
            let (reply, mut rx) = oneshot::channel();
            self.cmd.send(Request { cmd, at_ns: self.t, reply }).unwrap();
            self.tick(io);
            rx.try_recv().unwrap()
        }

        fn powered_and_homed(mut self) -> Self {
            self.tick(true);
            self.send(Cmd::Power(true)).unwrap();
            for _ in 0..200 {
                self.tick(true);
            }
            self.send(Cmd::Home).unwrap();
            for _ in 0..700 {
                self.tick(true);
            }
            assert!(self.l.core().snapshot().homed);
            self
        }
    }

    #[test]
    fn silent_safety_inputs_stop_the_robot_within_their_timeout() {
        // Before the fix the node handed the last inputs to the core every cycle, so the
        // core never saw them age: the robot ran on the last word of a dead publisher.
        let mut r = Rig::new().powered_and_homed();
        r.send(Cmd::MoveJoint([0.3, 0.6, 1.4, 0.0, 0.7, 0.0], 0.2)).unwrap();
        let last_word = r.t;
        let mut stopped_at = None;
        for _ in 0..300 {
            r.tick(false); // the publisher died
            if let Some(c) = r.l.core().snapshot().stopping.or(r.l.core().snapshot().latched) {
                assert_eq!(c, StopCause::SafetyIoSilent);
                stopped_at.get_or_insert(r.t);
            }
        }
        let at = stopped_at.expect("no stop");
        let timeout = ControllerConfig::default().safety_io_timeout_ms as u64 * P;
        assert!(at - last_word <= timeout + 2 * P, "stopped {} ms after the last message", (at - last_word) / P);
        // No reset while silent.
        assert!(r.send_io(Cmd::Reset, false).is_err());
    }

    #[test]
    fn an_unsafe_report_followed_by_a_clear_one_in_the_same_cycle_still_stops_the_robot() {
        // Before: newest wins — a second publisher's single `estop_pressed` (or an
        // unreadable message, counted unsafe) was overwritten by the safety I/O's next
        // clear report within the cycle, and no stop came (3–4 of 100 tries).
        for unsafe_one in [
            SafetyInputs { estop_pressed: true, ..SafetyInputs::all_clear() },
            SafetyInputs::default(), // what an unreadable message counts as
        ] {
            let mut r = Rig::new().powered_and_homed();
            r.send(Cmd::MoveJoint([0.3, 0.6, 1.4, 0.0, 0.7, 0.0], 0.2)).unwrap();
            r.tick(true);
            r.shared.set_inputs(unsafe_one, r.t);
            r.shared.set_inputs(SafetyInputs::all_clear(), r.t);
            r.tick(false);
            let s = r.l.core().snapshot();
            assert!(s.stopping.or(s.latched).is_some(), "no stop after {unsafe_one:?}");
        }
    }

    #[test]
    fn a_motion_command_that_arrived_before_a_stop_never_starts_after_it() {
        // The stop is a flag read before the commands; a move queued before it (it waited
        // in the queue while the stop overtook it) is refused, not started.
        let mut r = Rig::new().powered_and_homed();
        let (reply, mut rx) = oneshot::channel();
        let move_at = r.t;
        r.cmd
            .send(Request { cmd: Cmd::MoveJoint([0.3, 0.6, 1.4, 0.0, 0.7, 0.0], 0.2), at_ns: move_at, reply })
            .unwrap();
        r.shared.request_stop(move_at + 1);
        r.tick(true);
        let answer = rx.try_recv().unwrap();
        assert!(answer.is_err_and(|e| e.message.contains("a stop arrived after")), "the move was not refused");
        for _ in 0..50 {
            r.tick(true);
        }
        assert_eq!(r.l.core().group_state(), GroupState::Standby, "nothing moves");
        // A move that arrived after the stop runs.
        let (reply, mut rx) = oneshot::channel();
        r.cmd.send(Request { cmd: Cmd::MoveJoint([0.3, 0.6, 1.4, 0.0, 0.7, 0.0], 0.2), at_ns: r.t, reply }).unwrap();
        r.tick(true);
        assert_eq!(rx.try_recv().unwrap(), Ok(()));
        assert_eq!(r.l.core().group_state(), GroupState::Moving);
    }

    #[test]
    fn a_lapsed_lease_stops_the_robot_in_the_cycle_it_lapses() {
        let mut r = Rig::new().powered_and_homed();
        let mut lease = Lease::new(r.shared.lease_deadline.clone());
        lease.acquire("alice", Some(50.0), None, r.t).unwrap();
        let deadline = r.shared.lease_deadline.get();
        r.send(Cmd::MoveJoint([0.3, 0.6, 1.4, 0.0, 0.7, 0.0], 0.2)).unwrap();
        while r.t + P <= deadline {
            r.tick(true);
            let s = r.l.core().snapshot();
            assert!(s.stopping.is_none(), "stopped before the deadline: {:?}", s.stopping);
        }
        r.tick(true);
        assert_eq!(r.l.core().snapshot().stopping, Some(StopCause::LeaseExpired), "one cycle after the deadline");
        assert_eq!(r.shared.lease_deadline.get(), 0);
    }
}
