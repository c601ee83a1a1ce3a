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
    let state = Arc::new(Mutex::new(initial));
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
                let m =
                    st.lock().map(|g| g.clone()).unwrap_or_else(|_| SafetyIoMsg { estop_pressed: true, ..all_clear() });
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
                                apply(&mut g, &r);
                                g.clone()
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
