//! Recordings: `zenarm record` writes MCAP files Foxglove opens, `zenarm recover` saves the
//! complete part of one whose writer was killed, `zenarm replay` plays one back.
//!
//! Channels (JSON messages with JSON-schema schemas, `docs/recording.md`):
//! the controller's state, `/tf` (`foxglove.FrameTransforms`: base → link 1 … 6 → flange
//! from the recorded joints, for Foxglove's 3-D panel), stop events, commands, set-point
//! streams, safety I/O, program status and the legacy bridge's status. The file is chunked
//! and each chunk closed and flushed every second, so a recording cut off by SIGKILL keeps
//! all but (at most) its last second.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, anyhow, bail};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::transform::to_isometry;

/// One channel: its topic, schema name and JSON schema.
struct Chan {
    topic: String,
    schema: &'static str,
    json_schema: String,
}

/// The JSON schema of a message type, generated from its definition (the wire's types).
fn schema_of<T: schemars::JsonSchema>() -> String {
    serde_json::to_string(&schemars::schema_for!(T)).unwrap_or_else(|_| r#"{"type": "object"}"#.into())
}

/// foxglove.FrameTransforms, as Foxglove's JSON schema describes it.
const FRAME_TRANSFORMS_SCHEMA: &str = r#"{"type": "object", "title": "foxglove.FrameTransforms", "properties": {
 "transforms": {"type": "array", "items": {"type": "object", "title": "foxglove.FrameTransform", "properties": {
   "timestamp": {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
   "parent_frame_id": {"type": "string"},
   "child_frame_id": {"type": "string"},
   "translation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
   "rotation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}}}}}}"#;

/// A stop of the controller, once, as the recording's `stops` channel carries it.
#[derive(serde::Serialize, schemars::JsonSchema)]
#[schemars(title = "zenarm.StopEvent")]
struct StopEvent {
    /// When it began (controller time, ns).
    time_ns: u64,
    /// The cause's name (`emergency-stop`).
    cause: String,
    /// The cause with its joint, category and words.
    detail: zenarm_wire::msg::StopMsg,
}

fn channels(robot: &str) -> Vec<(&'static str, Chan)> {
    use zenarm_wire::msg::*;
    let t = |s: &str| format!("/zenarm/{robot}/{s}");
    let c = |topic: String, schema: &'static str, json_schema: String| Chan { topic, schema, json_schema };
    vec![
        ("state", c(t("state"), "zenarm.StateMsg", schema_of::<StateMsg>())),
        ("tf", c("/tf".into(), "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA.into())),
        ("stops", c(t("stops"), "zenarm.StopEvent", schema_of::<StopEvent>())),
        ("events", c(t("events"), "zenarm.EventMsg", schema_of::<EventMsg>())),
        ("stream/joints", c(t("stream/joints"), "zenarm.JointSetpointMsg", schema_of::<JointSetpointMsg>())),
        ("stream/pose", c(t("stream/pose"), "zenarm.PoseSetpointMsg", schema_of::<PoseSetpointMsg>())),
        ("teleop/twist", c(t("teleop/twist"), "zenarm.TwistMsg", schema_of::<TwistMsg>())),
        ("io/safety", c(t("io/safety"), "zenarm.SafetyIoMsg", schema_of::<SafetyIoMsg>())),
        ("program", c(t("program"), "zenarm.ProgramStatusMsg", schema_of::<ProgramStatusMsg>())),
    ]
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// An open recording.
struct Writer {
    w: mcap::Writer<BufWriter<File>>,
    ids: HashMap<&'static str, u16>,
    /// The channel of each legacy bridge (by its UDP port), added when it is first heard.
    bridges: HashMap<u16, u16>,
    bridge_schema: u16,
    robot: String,
    seq: u32,
    counts: BTreeMap<String, u64>,
    topics: HashMap<&'static str, String>,
    model: zenarm_kinematics::RobotModel,
    stops_seen: Option<u64>,
    last_flush: Instant,
}

impl Writer {
    fn create(path: &Path, robot: &str) -> Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let opts = mcap::WriteOptions::new().compression(None).profile("").library("zenarm");
        let mut w = opts.create(BufWriter::new(f)).map_err(|e| anyhow!("mcap: {e}"))?;
        let mut ids = HashMap::new();
        let mut topics = HashMap::new();
        for (key, c) in channels(robot) {
            let schema =
                w.add_schema(c.schema, "jsonschema", c.json_schema.as_bytes()).map_err(|e| anyhow!("mcap: {e}"))?;
            let id = w.add_channel(schema, &c.topic, "json", &BTreeMap::new()).map_err(|e| anyhow!("mcap: {e}"))?;
            ids.insert(key, id);
            topics.insert(key, c.topic);
        }
        let bridge_schema = w
            .add_schema(
                "zenarm.BridgeStatusMsg",
                "jsonschema",
                schema_of::<zenarm_wire::msg::BridgeStatusMsg>().as_bytes(),
            )
            .map_err(|e| anyhow!("mcap: {e}"))?;
        Ok(Self {
            w,
            ids,
            bridges: HashMap::new(),
            bridge_schema,
            robot: robot.to_string(),
            seq: 0,
            counts: BTreeMap::new(),
            topics,
            model: presets::rx60(),
            stops_seen: None,
            last_flush: Instant::now(),
        })
    }

    fn put(&mut self, key: &'static str, t: u64, data: &[u8]) -> Result<()> {
        let Some(&channel_id) = self.ids.get(key) else { return Ok(()) };
        let topic = self.topics.get(key).cloned().unwrap_or_default();
        self.write(channel_id, topic, t, data)
    }

    /// A legacy bridge's status, on the channel of its port.
    fn bridge(&mut self, port: u16, t: u64, data: &[u8]) -> Result<()> {
        let topic = format!("/{}", zenarm_wire::keys::bridge_status(&self.robot, port));
        let channel_id = match self.bridges.get(&port) {
            Some(&id) => id,
            None => {
                let id = self
                    .w
                    .add_channel(self.bridge_schema, &topic, "json", &BTreeMap::new())
                    .map_err(|e| anyhow!("mcap: {e}"))?;
                self.bridges.insert(port, id);
                id
            }
        };
        self.write(channel_id, topic, t, data)
    }

    fn write(&mut self, channel_id: u16, topic: String, t: u64, data: &[u8]) -> Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let h = mcap::records::MessageHeader { channel_id, sequence: self.seq, log_time: t, publish_time: t };
        self.w.write_to_known_channel(&h, data).map_err(|e| anyhow!("mcap: {e}"))?;
        *self.counts.entry(topic).or_default() += 1;
        // Close the chunk and flush every second: a crash loses at most that second.
        if self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.w.flush().map_err(|e| anyhow!("mcap: {e}"))?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// A state message: itself, the link frames of its joints, and new stop events.
    fn state(&mut self, t: u64, data: &[u8]) -> Result<()> {
        self.put("state", t, data)?;
        let Ok(m) = zenarm_wire::codec::decode::<zenarm_wire::msg::StateMsg>(data) else { return Ok(()) };
        if let Ok(frames) = self.model.link_frames(&m.state.joints) {
            let (sec, nsec) = (t / 1_000_000_000, t % 1_000_000_000);
            let mut prev = zenarm_kinematics::Pose::identity();
            let mut parent = "base".to_string();
            let mut transforms = Vec::new();
            for (i, f) in frames.iter().enumerate() {
                let rel = to_isometry(&(prev.inverse() * f));
                let child = format!("link{}", i + 1);
                let (tr, r) = (rel.translation.vector, rel.rotation);
                transforms.push(serde_json::json!({
                    "timestamp": {"sec": sec, "nsec": nsec},
                    "parent_frame_id": parent, "child_frame_id": child,
                    "translation": {"x": tr.x, "y": tr.y, "z": tr.z},
                    "rotation": {"x": r.i, "y": r.j, "z": r.k, "w": r.w},
                }));
                prev = *f;
                parent = child;
            }
            let tf = serde_json::json!({ "transforms": transforms });
            self.put("tf", t, tf.to_string().as_bytes())?;
        }
        // Stop events: each stop of the state's log once — those that happen while the
        // recording runs (the history before its first state is not this recording's).
        let newest = m.stops.iter().map(|e| e.time_ns).max().unwrap_or(0);
        let Some(seen) = self.stops_seen else {
            self.stops_seen = Some(newest);
            return self.stops_before(&m);
        };
        for e in m.stops.iter().filter(|e| e.time_ns > seen) {
            let ev = StopEvent { time_ns: e.time_ns, cause: e.cause.cause.clone(), detail: e.cause.clone() };
            self.put("stops", t, &serde_json::to_vec(&ev)?)?;
        }
        self.stops_seen = Some(seen.max(newest));
        Ok(())
    }

    /// The controller's stop history before the recording began, once, as one metadata
    /// record (`zenarm.stops_before_recording`: `count`, and each stop, oldest first, as
    /// `stop-<k>` → `<time_ns> ns: <cause>: <words>`) — not as messages of the `stops` channel, which
    /// carries only the stops that happen while it records.
    fn stops_before(&mut self, m: &zenarm_wire::msg::StateMsg) -> Result<()> {
        let mut metadata = BTreeMap::new();
        metadata.insert("count".to_string(), m.stops.len().to_string());
        for (k, e) in m.stops.iter().enumerate() {
            metadata.insert(format!("stop-{k:02}"), format!("{} ns: {}: {}", e.time_ns, e.cause.cause, e.cause.words));
        }
        let record = mcap::records::Metadata { name: "zenarm.stops_before_recording".into(), metadata };
        self.w.write_metadata(&record).map_err(|e| anyhow!("mcap: {e}"))
    }

    fn finish(mut self) -> Result<BTreeMap<String, u64>> {
        self.w.finish().map_err(|e| anyhow!("mcap: {e}"))?;
        Ok(self.counts)
    }
}

/// Records everything of `robot` that `s` sees into `path` until `stop` resolves or
/// `seconds` pass. In the controller's own session (`zenarm up --record`) that is every
/// publication to the controller too (set-points, safety I/O); a separate session sees
/// what the controller publishes, and the others' too when a zenoh router brokers them.
pub async fn record(
    s: &zenoh::Session,
    robot: &str,
    path: &Path,
    seconds: Option<f64>,
    stop: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let mut w = Writer::create(path, robot)?;
    let sub = s.declare_subscriber(format!("zenarm/{robot}/**")).await.map_err(|e| anyhow!("zenoh: {e}"))?;
    let prefix = format!("zenarm/{robot}/");
    let until = seconds.map(|x| tokio::time::Instant::now() + crate::deadline::bounded_secs(x));
    eprintln!("recording zenarm/{robot} into {} (Ctrl-C ends it)", path.display());
    tokio::pin!(stop);
    loop {
        let sleep = async {
            match until {
                Some(u) => tokio::time::sleep_until(u).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = &mut stop => break,
            _ = sleep => break,
            m = sub.recv_async() => {
                let Ok(m) = m else { break };
                let key = m.key_expr().as_str().strip_prefix(prefix.as_str()).unwrap_or("").to_string();
                let bytes = m.payload().to_bytes();
                let t = now_ns();
                match key.as_str() {
                    "state" => w.state(t, &bytes)?,
                    "events" => w.put("events", t, &bytes)?,
                    "stream/joints" => w.put("stream/joints", t, &bytes)?,
                    "stream/pose" => w.put("stream/pose", t, &bytes)?,
                    "teleop/twist" => w.put("teleop/twist", t, &bytes)?,
                    "io/safety" => w.put("io/safety", t, &bytes)?,
                    "program" => w.put("program", t, &bytes)?,
                    other => {
                        // bridge/udp/<port>/status
                        let port = other.strip_prefix("bridge/udp/").and_then(|r| r.strip_suffix("/status"));
                        if let Some(port) = port.and_then(|p| p.parse::<u16>().ok()) {
                            w.bridge(port, t, &bytes)?;
                        }
                    }
                }
            }
        }
    }
    let counts = w.finish()?;
    outln!("{}: {}", path.display(), summary(&counts));
    Ok(())
}

fn summary(counts: &BTreeMap<String, u64>) -> String {
    let parts: Vec<String> = counts.iter().map(|(k, v)| format!("{k} {v}")).collect();
    format!("{} messages ({})", counts.values().sum::<u64>(), parts.join(", "))
}

/// Copies the complete part of a recording whose writer died (no footer, maybe a torn
/// last chunk) into a valid MCAP file.
pub fn recover(broken: &Path, out: &Path) -> Result<()> {
    let bytes = std::fs::read(broken).with_context(|| format!("cannot read {}", broken.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!("{}: not an MCAP file (it does not start with the MCAP magic)", broken.display());
    }
    let stream = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(|e| anyhow!("{}: not an MCAP file ({e})", broken.display()))?;
    let f = File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library("zenarm")
        .create(BufWriter::new(f))
        .map_err(|e| anyhow!("mcap: {e}"))?;
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let (mut first, mut last) = (u64::MAX, 0u64);
    let mut cut = None;
    for m in stream {
        match m {
            Ok(m) => {
                first = first.min(m.log_time);
                last = last.max(m.log_time);
                *counts.entry(m.channel.topic.clone()).or_default() += 1;
                w.write(&m).map_err(|e| anyhow!("mcap: {e}"))?;
            }
            Err(e) => {
                cut = Some(e.to_string());
                break;
            }
        }
    }
    w.finish().map_err(|e| anyhow!("mcap: {e}"))?;
    if counts.is_empty() {
        bail!("{}: no complete chunk to recover", broken.display());
    }
    outln!(
        "{}: {} over {:.1} s{}",
        out.display(),
        summary(&counts),
        (last.saturating_sub(first)) as f64 * 1e-9,
        cut.map(|c| format!("; the rest was cut off ({c})")).unwrap_or_default()
    );
    Ok(())
}

/// Plays the state messages of a recording back on `zenarm/<robot>/state` (by default the
/// robot `replay`, so that a live controller is never confused with its past) at `speed`.
pub async fn replay(s: &zenoh::Session, path: &Path, robot: &str, speed: f64) -> Result<()> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        bail!("--speed must be in (0, 100]");
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!("{}: not an MCAP file (it does not start with the MCAP magic)", path.display());
    }
    let stream = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(|e| anyhow!("{}: not an MCAP file ({e})", path.display()))?;
    let key = format!("zenarm/{robot}/state");
    let encoding = zenarm_client::ask::encoding::<zenarm_wire::msg::StateMsg>();
    let (mut t0, start) = (None, tokio::time::Instant::now());
    let mut n = 0u64;
    for m in stream {
        let Ok(m) = m else { break }; // a cut-off recording plays up to its cut
        if !m.channel.topic.ends_with("/state") {
            continue;
        }
        let t = *t0.get_or_insert(m.log_time);
        let at = start + crate::deadline::bounded_secs((m.log_time.saturating_sub(t)) as f64 * 1e-9 / speed);
        tokio::select! {
            _ = tokio::signal::ctrl_c() => break,
            _ = tokio::time::sleep_until(at) => {}
        }
        s.put(&key, m.data.to_vec()).encoding(encoding.clone()).await.map_err(|e| anyhow!("zenoh: {e}"))?;
        n += 1;
    }
    outln!("replayed {n} states of {} on {key}", path.display());
    Ok(())
}
