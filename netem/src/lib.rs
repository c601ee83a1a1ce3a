//! A network impairment proxy in user space (this machine's kernel has no `netem`): it
//! forwards TCP or UDP between two loopback endpoints with a one-way delay, jitter, loss
//! (UDP datagrams dropped, in bursts if asked; TCP segments *stalled*, as a retransmission
//! would), a bandwidth cap, reordering (UDP), outage windows and a flapping link. Seeded:
//! the same seed gives the same impairment decisions, so a failing run can be repeated.
//!
//! Each direction has its own queue, bounded ([`QUEUE_LIMIT`] chunks or datagrams): a full
//! TCP queue stops reading (back-pressure, as a real link's window), a full UDP queue drops.
//! Timing runs on plain threads with `std::thread::sleep`, precise to tens of µs — the LAN
//! scenario's 0.2 ms needs better than tokio's 1 ms timer.
//!
//! Over 500 lines: the TCP and UDP forwarders share the impairment model and its queue, and
//! a third of the file is their tests.

use std::collections::BinaryHeap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Most chunks (TCP) or datagrams (UDP) queued per direction.
pub const QUEUE_LIMIT: usize = 4096;

/// What the link does to traffic (the same both ways).
#[derive(Debug, Clone, PartialEq)]
pub struct Impairment {
    /// One-way delay.
    pub delay: Duration,
    /// Jitter: each chunk's delay is `delay ± jitter`, uniform (never below zero).
    pub jitter: Duration,
    /// Probability that a datagram is lost (UDP) or that a TCP chunk stalls for `tcp_stall`.
    pub loss: f64,
    /// Each loss takes this many consecutive datagrams or chunks with it (1 = independent).
    pub burst: usize,
    /// How long a "lost" TCP chunk is held (a retransmission timeout; Linux's least is 200 ms).
    pub tcp_stall: Duration,
    /// Bandwidth cap, bits per second.
    pub bandwidth_bps: Option<u64>,
    /// Probability that a datagram is held back one extra `delay + 1 ms`, so later ones pass it (UDP).
    pub reorder: f64,
    /// Outage windows, from the proxy's start: nothing passes (UDP dropped, TCP held).
    pub outages: Vec<(Duration, Duration)>,
    /// A flapping link: up for `.0`, down for `.1`, repeating from the start.
    pub flap: Option<(Duration, Duration)>,
    /// Seed of the impairment decisions.
    pub seed: u64,
}

impl Default for Impairment {
    fn default() -> Self {
        Self {
            delay: Duration::ZERO,
            jitter: Duration::ZERO,
            loss: 0.0,
            burst: 1,
            tcp_stall: Duration::from_millis(200),
            bandwidth_bps: None,
            reorder: 0.0,
            outages: Vec::new(),
            flap: None,
            seed: 1,
        }
    }
}

impl Impairment {
    /// A link with only a one-way delay and jitter.
    pub fn delay(delay_ms: f64, jitter_ms: f64) -> Self {
        Self {
            delay: Duration::from_secs_f64(delay_ms * 1e-3),
            jitter: Duration::from_secs_f64(jitter_ms * 1e-3),
            ..Default::default()
        }
    }

    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.loss) || !(0.0..=1.0).contains(&self.reorder) {
            return Err("loss and reorder are probabilities in [0, 1]".into());
        }
        if self.burst == 0 {
            return Err("burst is at least 1".into());
        }
        if self.bandwidth_bps == Some(0) {
            return Err("a bandwidth cap of 0 passes nothing".into());
        }
        if self.flap.is_some_and(|(up, _)| up.is_zero()) {
            return Err("a flapping link must be up for some time".into());
        }
        Ok(())
    }

    /// When the link is next up at or after `t` (time since the start).
    fn up_at(&self, t: Duration) -> Duration {
        let mut t = t;
        // Windows may chain (an outage inside a flap's down time): iterate to a fixed point.
        for _ in 0..16 {
            let before = t;
            for &(a, b) in &self.outages {
                if t >= a && t < b {
                    t = b;
                }
            }
            if let Some((up, down)) = self.flap {
                let period = up + down;
                let phase = Duration::from_nanos((t.as_nanos() % period.as_nanos().max(1)) as u64);
                if phase >= up {
                    t += period - phase;
                }
            }
            if t == before {
                break;
            }
        }
        t
    }
}

/// The impairment decisions' generator: seeded fastrand (the workspace's one).
#[derive(Debug, Clone)]
struct Rng(fastrand::Rng);

impl Rng {
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        self.0.f64()
    }
}

/// What one direction decides for each chunk.
struct Shaper {
    imp: Impairment,
    rng: Rng,
    start: Instant,
    burst_left: usize,
    last_release: Instant,
    bw_free: Instant,
}

enum Fate {
    Deliver(Instant),
    Drop,
}

impl Shaper {
    fn new(imp: Impairment, start: Instant, dir: u64) -> Self {
        let seed = imp.seed ^ dir.wrapping_mul(0xA24B_AED4_963E_E407);
        Self {
            imp,
            rng: Rng(fastrand::Rng::with_seed(seed)),
            start,
            burst_left: 0,
            last_release: start,
            bw_free: start,
        }
    }

    fn lost(&mut self) -> bool {
        if self.burst_left > 0 {
            self.burst_left -= 1;
            return true;
        }
        if self.imp.loss > 0.0 && self.rng.unit() < self.imp.loss {
            self.burst_left = self.imp.burst - 1;
            return true;
        }
        false
    }

    fn jittered(&mut self) -> Duration {
        let j = self.imp.jitter.as_secs_f64();
        let d = self.imp.delay.as_secs_f64() + if j > 0.0 { (2.0 * self.rng.unit() - 1.0) * j } else { 0.0 };
        Duration::from_secs_f64(d.max(0.0))
    }

    fn bandwidth(&mut self, t: Instant, len: usize) -> Instant {
        match self.imp.bandwidth_bps {
            Some(bps) => {
                let t = t.max(self.bw_free);
                self.bw_free = t + Duration::from_secs_f64(len as f64 * 8.0 / bps as f64);
                self.bw_free
            }
            None => t,
        }
    }

    /// A TCP chunk: never dropped; order kept (release times never go backwards). `true`
    /// when it stalls (a "lost" segment waiting for its retransmission).
    fn tcp(&mut self, now: Instant, len: usize) -> (Instant, bool) {
        let up = self.start + self.imp.up_at(now - self.start);
        let mut t = up + self.jittered();
        let stalled = self.lost();
        if stalled {
            t += self.imp.tcp_stall;
        }
        let t = self.bandwidth(t.max(self.last_release), len);
        self.last_release = t;
        (t, stalled)
    }

    /// A UDP datagram: dropped when lost or sent while the link is down.
    fn udp(&mut self, now: Instant, len: usize) -> Fate {
        if self.imp.up_at(now - self.start) != now - self.start || self.lost() {
            return Fate::Drop;
        }
        let mut t = now + self.jittered();
        if self.imp.reorder > 0.0 && self.rng.unit() < self.imp.reorder {
            t += self.imp.delay + Duration::from_millis(1);
        }
        Fate::Deliver(self.bandwidth(t, len))
    }
}

/// Counters of a proxy.
#[derive(Debug, Default)]
pub struct ProxyStats {
    /// Chunks or datagrams delivered.
    pub delivered: AtomicU64,
    /// Datagrams dropped (loss, outage, full queue).
    pub dropped: AtomicU64,
    /// Chunks stalled (TCP "losses").
    pub stalled: AtomicU64,
    /// The longest queue seen, in chunks or datagrams.
    pub max_queue: AtomicU64,
}

/// The impairment in force, its epoch (time zero of its windows) and a version number
/// the forwarding threads watch.
struct Live {
    now: Mutex<(Impairment, Instant)>,
    version: AtomicU64,
}

impl Live {
    fn new(imp: Impairment) -> Arc<Self> {
        Arc::new(Self { now: Mutex::new((imp, Instant::now())), version: AtomicU64::new(0) })
    }

    /// Reloads `shaper` if the impairment changed since it was built.
    fn refresh(&self, shaper: &mut Shaper, seen: &mut u64, dir: u64) {
        let v = self.version.load(Ordering::Acquire);
        if v != *seen {
            *seen = v;
            if let Ok(g) = self.now.lock() {
                *shaper = Shaper::new(g.0.clone(), g.1, dir.wrapping_add(v));
            }
        }
    }
}

/// A running proxy; dropping it stops it.
pub struct Proxy {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    stats: Arc<ProxyStats>,
    live: Arc<Live>,
}

impl Proxy {
    /// Where clients connect or send.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The counters.
    pub fn stats(&self) -> &ProxyStats {
        &self.stats
    }

    /// Replaces the impairment from now on, for traffic in flight on every connection; its
    /// outage and flap windows count from now.
    pub fn impair(&self, imp: Impairment) -> Result<(), String> {
        imp.validate()?;
        if let Ok(mut g) = self.live.now.lock() {
            *g = (imp, Instant::now());
        }
        self.live.version.fetch_add(1, Ordering::AcqRel);
        Ok(())
    }

    /// Stops forwarding.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop();
    }
}

fn note_queue(stats: &ProxyStats, len: usize) {
    stats.max_queue.fetch_max(len as u64, Ordering::Relaxed);
}

/// A TCP proxy: accepts on `listen` (port 0 picks one), connects each client to `upstream`.
pub fn tcp(listen: SocketAddr, upstream: SocketAddr, imp: Impairment) -> std::io::Result<Proxy> {
    imp.validate().map_err(std::io::Error::other)?;
    let l = TcpListener::bind(listen)?;
    l.set_nonblocking(true)?;
    let addr = l.local_addr()?;
    let stop = Arc::new(AtomicBool::new(false));
    let stats = Arc::new(ProxyStats::default());
    let live = Live::new(imp);
    let (st, sa, sh) = (stop.clone(), stats.clone(), live.clone());
    std::thread::Builder::new().name("netem-tcp-accept".into()).spawn(move || {
        let mut conn = 0u64;
        while !st.load(Ordering::Relaxed) {
            match l.accept() {
                Ok((client, _)) => {
                    let Ok(server) = TcpStream::connect(upstream) else { continue };
                    let _ = client.set_nonblocking(false);
                    conn += 1;
                    for (dir, (from, to)) in
                        [(client.try_clone(), server.try_clone()), (server.try_clone(), client.try_clone())]
                            .into_iter()
                            .enumerate()
                    {
                        let (Ok(from), Ok(to)) = (from, to) else { continue };
                        pump_tcp(from, to, sh.clone(), conn * 2 + dir as u64, st.clone(), sa.clone());
                    }
                }
                Err(_) => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    })?;
    Ok(Proxy { addr, stop, stats, live })
}

fn pump_tcp(
    mut from: TcpStream,
    mut to: TcpStream,
    live: Arc<Live>,
    dir: u64,
    stop: Arc<AtomicBool>,
    stats: Arc<ProxyStats>,
) {
    let _ = from.set_nodelay(true);
    let _ = to.set_nodelay(true);
    let _ = from.set_read_timeout(Some(Duration::from_millis(50)));
    let (tx, rx) = mpsc::sync_channel::<(Instant, Vec<u8>)>(QUEUE_LIMIT);
    let queued = Arc::new(AtomicU64::new(0));
    let (s1, q1, st1) = (stop.clone(), queued.clone(), stats.clone());
    let _ = std::thread::Builder::new().name("netem-tcp-read".into()).spawn(move || {
        let mut buf = vec![0u8; 16 * 1024];
        let mut shaper = Shaper::new(Impairment::default(), Instant::now(), dir);
        let mut seen = u64::MAX;
        while !s1.load(Ordering::Relaxed) {
            match from.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    live.refresh(&mut shaper, &mut seen, dir);
                    let (t, stalled) = shaper.tcp(Instant::now(), n);
                    if stalled {
                        st1.stalled.fetch_add(1, Ordering::Relaxed);
                    }
                    let q = q1.fetch_add(1, Ordering::Relaxed) + 1;
                    note_queue(&st1, q as usize);
                    if tx.send((t, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(_) => break,
            }
        }
    });
    let _ = std::thread::Builder::new().name("netem-tcp-write".into()).spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            let Ok((t, bytes)) = rx.recv_timeout(Duration::from_millis(50)) else {
                if matches!(rx.try_recv(), Err(mpsc::TryRecvError::Disconnected)) {
                    break;
                }
                continue;
            };
            queued.fetch_sub(1, Ordering::Relaxed);
            sleep_until(t, &stop);
            if to.write_all(&bytes).is_err() {
                break;
            }
            stats.delivered.fetch_add(1, Ordering::Relaxed);
        }
        let _ = to.shutdown(std::net::Shutdown::Both);
    });
}

fn sleep_until(t: Instant, stop: &AtomicBool) {
    loop {
        let now = Instant::now();
        if now >= t || stop.load(Ordering::Relaxed) {
            return;
        }
        std::thread::sleep((t - now).min(Duration::from_millis(50)));
    }
}

struct Timed {
    at: Instant,
    seq: u64,
    to: SocketAddr,
    via_upstream: bool,
    bytes: Vec<u8>,
}

impl PartialEq for Timed {
    fn eq(&self, o: &Self) -> bool {
        (self.at, self.seq) == (o.at, o.seq)
    }
}
impl Eq for Timed {}
impl PartialOrd for Timed {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Timed {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // A min-heap on (time, arrival order).
        (o.at, o.seq).cmp(&(self.at, self.seq))
    }
}

/// A UDP proxy for one client at a time: datagrams to `listen` go to `upstream` from a
/// socket of the proxy's; the answers go back to the client's last address.
pub fn udp(listen: SocketAddr, upstream: SocketAddr, imp: Impairment) -> std::io::Result<Proxy> {
    imp.validate().map_err(std::io::Error::other)?;
    let front = UdpSocket::bind(listen)?;
    let addr = front.local_addr()?;
    let back = UdpSocket::bind(SocketAddr::new(upstream.ip(), 0))?;
    front.set_read_timeout(Some(Duration::from_millis(20)))?;
    back.set_read_timeout(Some(Duration::from_millis(20)))?;
    let stop = Arc::new(AtomicBool::new(false));
    let stats = Arc::new(ProxyStats::default());
    let live = Live::new(imp);
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
    let heap = Arc::new((Mutex::new(BinaryHeap::<Timed>::new()), std::sync::Condvar::new()));
    let seq = Arc::new(AtomicU64::new(0));
    for (dir, upstream_side) in [(0u64, false), (1u64, true)] {
        let sock = if upstream_side { back.try_clone()? } else { front.try_clone()? };
        let (st, sa, sh, cl, hp, sq) =
            (stop.clone(), stats.clone(), live.clone(), client.clone(), heap.clone(), seq.clone());
        std::thread::Builder::new().name("netem-udp-read".into()).spawn(move || {
            let mut shaper = Shaper::new(Impairment::default(), Instant::now(), dir);
            let mut seen = u64::MAX;
            let mut buf = vec![0u8; 65536];
            while !st.load(Ordering::Relaxed) {
                let Ok((n, src)) = sock.recv_from(&mut buf) else { continue };
                sh.refresh(&mut shaper, &mut seen, dir);
                let to = if upstream_side {
                    match cl.lock().ok().and_then(|c| *c) {
                        Some(c) => c,
                        None => continue,
                    }
                } else {
                    if let Ok(mut c) = cl.lock() {
                        *c = Some(src);
                    }
                    upstream
                };
                match shaper.udp(Instant::now(), n) {
                    Fate::Drop => {
                        sa.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Fate::Deliver(at) => {
                        let (lock, cv) = &*hp;
                        let Ok(mut h) = lock.lock() else { break };
                        if h.len() >= QUEUE_LIMIT {
                            sa.dropped.fetch_add(1, Ordering::Relaxed);
                            continue;
                        }
                        let s = sq.fetch_add(1, Ordering::Relaxed);
                        h.push(Timed { at, seq: s, to, via_upstream: !upstream_side, bytes: buf[..n].to_vec() });
                        note_queue(&sa, h.len());
                        cv.notify_one();
                    }
                }
            }
        })?;
    }
    let (st, sa) = (stop.clone(), stats.clone());
    std::thread::Builder::new().name("netem-udp-send".into()).spawn(move || {
        let (lock, cv) = &*heap;
        while !st.load(Ordering::Relaxed) {
            let Ok(mut h) = lock.lock() else { break };
            let next = h.peek().map(|t| t.at);
            match next {
                None => {
                    let _ = cv.wait_timeout(h, Duration::from_millis(20));
                }
                Some(at) if at > Instant::now() => {
                    let wait = at - Instant::now();
                    if wait > Duration::from_millis(2) {
                        let _ = cv.wait_timeout(h, wait - Duration::from_millis(1));
                    } else {
                        drop(h);
                        std::thread::sleep(wait);
                    }
                }
                Some(_) => {
                    let Some(t) = h.pop() else { continue };
                    drop(h);
                    let sock = if t.via_upstream { &back } else { &front };
                    if sock.send_to(&t.bytes, t.to).is_ok() {
                        sa.delivered.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    })?;
    Ok(Proxy { addr, stop, stats, live })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn windows_and_flaps_give_the_next_up_time() {
        let ms = Duration::from_millis;
        let imp = Impairment { outages: vec![(ms(100), ms(300))], flap: Some((ms(50), ms(10))), ..Default::default() };
        assert_eq!(imp.up_at(ms(20)), ms(20));
        assert_eq!(imp.up_at(ms(55)), ms(60)); // flap down 50–60
        assert_eq!(imp.up_at(ms(150)), ms(300)); // outage; 300 is in a flap's up phase (300 % 60 = 0)
        assert_eq!(imp.up_at(ms(170)), ms(300));
    }

    #[test]
    fn the_same_seed_makes_the_same_decisions() {
        let imp = Impairment { loss: 0.3, burst: 2, ..Impairment::delay(5.0, 3.0) };
        let t0 = Instant::now();
        let run = |seed| {
            let mut s = Shaper::new(Impairment { seed, ..imp.clone() }, t0, 0);
            (0..1000).map(|i| matches!(s.udp(t0 + Duration::from_millis(i), 24), Fate::Drop)).collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        let lost = run(7).iter().filter(|d| **d).count();
        // 30 % loss events, each taking 2: about 46 % of datagrams (p/(1+p) · 2 ≈ 0.46).
        assert!((350..=570).contains(&lost), "{lost}");
    }

    #[test]
    fn the_bandwidth_cap_spaces_chunks_and_tcp_keeps_its_order() {
        let t0 = Instant::now();
        // 80 kbit/s: a 1 000-byte chunk takes 100 ms on the wire.
        let mut s = Shaper::new(Impairment { bandwidth_bps: Some(80_000), ..Impairment::delay(5.0, 4.0) }, t0, 0);
        let mut last = t0;
        for i in 0..10 {
            let (t, stalled) = s.tcp(t0 + Duration::from_millis(i), 1000);
            assert!(!stalled);
            assert!(t >= last, "TCP order kept");
            if i > 0 {
                assert!(t - last >= Duration::from_millis(99), "chunk {i} only {:?} after the last", t - last);
            }
            last = t;
        }
    }

    #[test]
    fn reordering_lets_later_datagrams_pass_and_outages_drop() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let imp = Impairment { reorder: 0.5, outages: vec![(ms(100), ms(200))], ..Impairment::delay(10.0, 0.0) };
        let mut s = Shaper::new(imp, t0, 3);
        let mut times = Vec::new();
        for i in 0..50u64 {
            match s.udp(t0 + ms(i), 24) {
                Fate::Deliver(t) => times.push(t),
                Fate::Drop => panic!("no loss configured before the outage"),
            }
        }
        let passed = times.windows(2).filter(|w| w[1] < w[0]).count();
        assert!(passed > 5, "only {passed} datagrams overtaken");
        assert!(matches!(s.udp(t0 + ms(150), 24), Fate::Drop), "sent during the outage");
        assert!(matches!(s.udp(t0 + ms(250), 24), Fate::Deliver(_)));
    }

    #[test]
    fn a_tcp_loss_stalls_instead_of_dropping() {
        let t0 = Instant::now();
        let mut s = Shaper::new(Impairment { loss: 1.0, ..Impairment::delay(1.0, 0.0) }, t0, 0);
        let (t, stalled) = s.tcp(t0, 100);
        assert!(stalled);
        assert!(t - t0 >= Duration::from_millis(200));
    }
}
