//! The simulated safety I/O: a publisher of its own, as a real safety I/O node would be.
//! It publishes the inputs on `io/safety` every [`PERIOD`] — the controller's heartbeat of
//! them, timed from arrival: when this node dies the robot stops (`safety-io-silent`,
//! within `safety_io_timeout_ms`) and cannot be reset until the inputs are heard again.
//! Its inputs change through the queryable `io/sim` ([`SimIoRequest`] → the new
//! [`SafetyIoMsg`]), which the pendant's and the command line's simulated buttons use; a
//! real safety I/O has switches instead, and no such key.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use zenarm_client::ask::encoding;
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;

use crate::NodeError;

/// How often the inputs are published: five messages within the controller's default
/// timeout of 100 ms.
pub const PERIOD: Duration = Duration::from_millis(20);

/// The SCHED_FIFO priority of the publishing thread when real-time is on: it stands for a
/// safety I/O's hardware, which a busy computer does not delay — below the control
/// thread's (80), above zenoh's threads (`ZENOH_PRIORITY`, 70) and everything else.
pub const SAFETY_IO_PRIORITY: i32 = 75;

/// The inputs the simulated safety I/O starts with: all clear, the enabling device held.
pub fn all_clear() -> SafetyIoMsg {
    SafetyIoMsg {
        v: VERSION,
        estop_pressed: false,
        enabling: EnablingMsg::Enabled,
        light_curtain_clear: true,
        door_closed: true,
    }
}

/// The simulated inputs, and until when a held enabling device lasts without a renewal
/// (`SimIoRequest.hold_ms`; `None`: as set, until changed).
struct Sim {
    inputs: SafetyIoMsg,
    enabling_until: Option<std::time::Instant>,
}

impl Sim {
    /// The inputs at `now`: a hold that was not renewed in time is let go (released).
    fn at(&mut self, now: std::time::Instant) -> SafetyIoMsg {
        if self.enabling_until.is_some_and(|until| until <= now) {
            self.inputs.enabling = EnablingMsg::Released;
            self.enabling_until = None;
        }
        self.inputs.clone()
    }

    /// A request, arrived at `now` (a hold is timed from its arrival).
    fn apply(&mut self, r: &SimIoRequest, now: std::time::Instant) {
        if r.enabling.is_some() {
            self.enabling_until = r.hold_ms.map(|ms| now + Duration::from_millis(u64::from(ms)));
        }
        apply(&mut self.inputs, r);
    }
}

fn apply(m: &mut SafetyIoMsg, r: &SimIoRequest) {
    if let Some(x) = r.estop_pressed {
        m.estop_pressed = x;
    }
    if let Some(x) = r.enabling {
        m.enabling = x;
    }
    if let Some(x) = r.light_curtain_clear {
        m.light_curtain_clear = x;
    }
    if let Some(x) = r.door_closed {
        m.door_closed = x;
    }
}

/// Runs the simulated safety I/O of `robot` on `session` until `shutdown` resolves.
pub async fn run(
    session: Session,
    robot: &str,
    initial: SafetyIoMsg,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    run_with(session, robot, initial, None, shutdown).await
}

/// [`run`] with its publishing thread at SCHED_FIFO `priority` (`zenarm up` asks
/// [`SAFETY_IO_PRIORITY`] unless `--no-realtime`).
pub async fn run_with(
    session: Session,
    robot: &str,
    initial: SafetyIoMsg,
    priority: Option<i32>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    if !keys::valid_name(robot) {
        return Err(NodeError::Name(robot.into()));
    }
    let state = Arc::new(Mutex::new(Sim { inputs: initial, enabling_until: None }));
    let key = keys::io_safety(robot);
    let sim = session.declare_queryable(keys::io_sim(robot)).await?;
    let _token = session.liveliness().declare_token(keys::alive(robot, "safety-io")).await?;
    // The cyclic publication runs on a thread of its own, as a safety I/O's cycle would:
    // the async tasks of a loaded process may stall, its heartbeat must not.
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (st, sk, ss, stp) = (state.clone(), key.clone(), session.clone(), stop.clone());
    let cycle = std::thread::Builder::new()
        .name("zenarm-safety-io".into())
        .spawn(move || {
            use zenoh::Wait;
            if let Some(p) = priority {
                let r = zenarm_controller::rt::setup_realtime(p);
                if let Err(e) = &r.fifo {
                    eprintln!("simulated safety I/O: {e}; its heartbeat runs at normal priority");
                }
            }
            let mut next = std::time::Instant::now();
            while !stp.load(std::sync::atomic::Ordering::Relaxed) {
                let m = st
                    .lock()
                    .map(|mut g| g.at(std::time::Instant::now()))
                    .unwrap_or_else(|_| SafetyIoMsg { estop_pressed: true, ..all_clear() });
                if let Ok(b) = encode(&m) {
                    let _ = ss.put(&sk, b).encoding(encoding::<SafetyIoMsg>()).wait();
                }
                next += PERIOD;
                let now = std::time::Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else {
                    next = now; // late: no burst of catch-up messages
                }
            }
        })
        .map_err(|e| NodeError::Zenoh(format!("safety I/O thread: {e}")))?;
    let publish = |m: &SafetyIoMsg| {
        let (session, key) = (session.clone(), key.clone());
        let bytes = encode(m);
        async move {
            if let Ok(b) = bytes {
                let _ = session.put(&key, b).encoding(encoding::<SafetyIoMsg>()).await;
            }
        }
    };
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = sim.recv_async() => {
                let Ok(q) = q else { break };
                let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let answer = match decode::<SimIoRequest>(&bytes) {
                    Ok(r) => {
                        let m = match state.lock() {
                            Ok(mut g) => {
                                let now = std::time::Instant::now();
                                g.apply(&r, now);
                                g.at(now)
                            }
                            Err(_) => continue,
                        };
                        // Published at once: a pressed e-stop does not wait for the next cycle.
                        publish(&m).await;
                        encode(&m).map(|b| (b, encoding::<SafetyIoMsg>()))
                    }
                    Err(e) => encode(&CommandReply::of_decode(&e)).map(|b| (b, encoding::<CommandReply>())),
                };
                if let Ok((b, enc)) = answer {
                    let _ = q.reply(q.key_expr().clone(), b).encoding(enc).await;
                }
            }
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || cycle.join()).await;
    Ok(())
}

/// Starts the simulated safety I/O of `robot` (all clear) in a task; it ends when the
/// returned sender is dropped or sent `true` (tests and `zenarm up`'s helpers).
pub fn spawn(session: &Session, robot: &str) -> tokio::sync::watch::Sender<bool> {
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let (s, r) = (session.clone(), robot.to_string());
    tokio::spawn(async move {
        let _ = run(s, &r, all_clear(), async move {
            let _ = rx.changed().await;
        })
        .await;
    });
    stop
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::*;

    fn hold(ms: Option<u32>) -> SimIoRequest {
        SimIoRequest { enabling: Some(EnablingMsg::Enabled), hold_ms: ms, ..Default::default() }
    }

    /// A pendant's hold (`hold_ms`) lasts from its arrival; renewed it goes on; not renewed
    /// the simulated I/O lets go of it itself — a pendant that goes away cannot leave the
    /// device held. A standing hold (no `hold_ms`, the command line's) stays.
    #[test]
    fn a_hold_that_is_not_renewed_is_let_go_and_a_standing_one_stays() {
        let t0 = Instant::now();
        let ms = |n: u64| Duration::from_millis(n);
        let mut s =
            Sim { inputs: SafetyIoMsg { enabling: EnablingMsg::Released, ..all_clear() }, enabling_until: None };
        s.apply(&hold(Some(600)), t0);
        assert_eq!(s.at(t0 + ms(599)).enabling, EnablingMsg::Enabled);
        s.apply(&hold(Some(600)), t0 + ms(500));
        assert_eq!(s.at(t0 + ms(1000)).enabling, EnablingMsg::Enabled, "renewed at 500 ms: held to 1100 ms");
        // Another input changed meanwhile does not touch the hold's time.
        s.apply(&SimIoRequest { door_closed: Some(false), ..Default::default() }, t0 + ms(1050));
        assert_eq!(s.at(t0 + ms(1100)).enabling, EnablingMsg::Released, "not renewed: let go");
        assert!(!s.at(t0 + ms(1100)).door_closed);
        assert_eq!(s.at(t0 + ms(5000)).enabling, EnablingMsg::Released, "and it stays released");
        s.apply(&hold(None), t0 + ms(6000));
        assert_eq!(s.at(t0 + ms(600_000)).enabling, EnablingMsg::Enabled, "a standing hold stays");
        // A release ends a pendant's hold at once; a hold after it starts again.
        s.apply(&hold(Some(600)), t0 + ms(700_000));
        s.apply(&SimIoRequest { enabling: Some(EnablingMsg::Released), ..Default::default() }, t0 + ms(700_100));
        assert_eq!(s.at(t0 + ms(700_200)).enabling, EnablingMsg::Released);
        assert_eq!(s.enabling_until, None);
    }
}
