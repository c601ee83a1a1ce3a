//! Holding control of a robot: the lease, its heartbeat, and the signature of every
//! message sent under it ([`zenarm_wire::auth`]).
//!
//! ```no_run
//! # async fn demo(s: zenoh::Session) -> Result<(), zenarm_client::Refusal> {
//! use zenarm_client::Control;
//! use zenarm_wire::msg::Command;
//! let c = Control::acquire(&s, "rx60", "alice", 500.0).await?;
//! c.command(Command::Power { on: true }).await?;
//! c.release().await?;
//! # Ok(()) }
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use zenarm_wire::auth::Secret;
use zenarm_wire::codec::{Message, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use crate::ask::{COMMAND_TIMEOUT, Refusal, encoding, query};

struct Inner {
    session: zenoh::Session,
    robot: String,
    lease: String,
    secret: Secret,
    holder: String,
    ttl_ms: f64,
    seq: AtomicU64,
    lost: AtomicBool,
    lost_tx: tokio::sync::watch::Sender<bool>,
}

/// Control of one robot, kept by a heartbeat at four times the lease's rate until it is
/// released or dropped (a dropped `Control` stops its heartbeat; the lease then lapses and
/// the controller makes a controlled stop if the robot was moving).
pub struct Control {
    inner: Arc<Inner>,
    beat: tokio::task::JoinHandle<()>,
}

impl Drop for Control {
    fn drop(&mut self) {
        self.beat.abort();
    }
}

impl Control {
    /// Takes control of `robot` as `client` (a name for people) with time to live `ttl_ms`.
    pub async fn acquire(s: &zenoh::Session, robot: &str, client: &str, ttl_ms: f64) -> Result<Self, Refusal> {
        Self::take(s, robot, LeaseRequest::acquire(client, ttl_ms)).await
    }

    /// Takes control with a hand-over ticket of the holder ([`Control::hand_over`]).
    pub async fn redeem(
        s: &zenoh::Session,
        robot: &str,
        client: &str,
        ticket: &str,
        ttl_ms: f64,
    ) -> Result<Self, Refusal> {
        let mut r = LeaseRequest::acquire(client, ttl_ms);
        r.ticket = Some(ticket.into());
        Self::take(s, robot, r).await
    }

    async fn take(s: &zenoh::Session, robot: &str, req: LeaseRequest) -> Result<Self, Refusal> {
        let key = keys::cmd(robot, "lease");
        let payload = encode(&req).map_err(|e| Refusal::Silent(e.to_string()))?;
        let r: LeaseReply = query(s, &key, payload, None, COMMAND_TIMEOUT).await?;
        let secret = r
            .secret
            .as_deref()
            .and_then(Secret::from_hex)
            .ok_or_else(|| Refusal::Silent(format!("{key}: the reply has no lease secret")))?;
        let (lost_tx, _) = tokio::sync::watch::channel(false);
        let inner = Arc::new(Inner {
            session: s.clone(),
            robot: robot.to_string(),
            lease: r.lease,
            secret,
            holder: r.holder,
            ttl_ms: r.ttl_ms,
            seq: AtomicU64::new(1), // one counter for every signed message of the lease
            lost: AtomicBool::new(false),
            lost_tx,
        });
        let beat = tokio::spawn(heartbeat(inner.clone()));
        Ok(Self { inner, beat })
    }

    /// The lease id.
    pub fn lease(&self) -> &str {
        &self.inner.lease
    }

    /// The holder's name, as the controller shows it.
    pub fn holder(&self) -> &str {
        &self.inner.holder
    }

    /// The robot.
    pub fn robot(&self) -> &str {
        &self.inner.robot
    }

    /// The session.
    pub fn session(&self) -> &zenoh::Session {
        &self.inner.session
    }

    /// `true` once the controller refused a heartbeat: control was lost (expired,
    /// taken over by a hand-over, or the controller restarted).
    pub fn is_lost(&self) -> bool {
        self.inner.lost.load(Ordering::Acquire)
    }

    /// Resolves when control is lost.
    pub async fn lost(&self) {
        let mut rx = self.inner.lost_tx.subscribe();
        let _ = rx.wait_for(|l| *l).await;
    }

    /// The next sequence number.
    pub fn next_seq(&self) -> u64 {
        self.inner.seq.fetch_add(1, Ordering::AcqRel)
    }

    /// The signature of `payload` sent on `key`, for the attachment.
    pub fn sign(&self, key: &str, payload: &[u8]) -> String {
        self.inner.secret.sign(key, payload)
    }

    /// A command, signed; its reply (`ok` or a refusal).
    pub async fn command(&self, command: Command) -> Result<CommandReply, Refusal> {
        let key = keys::cmd(&self.inner.robot, command.verb());
        let req = CommandRequest { lease: Some(self.inner.lease.clone()), seq: Some(self.next_seq()), command };
        let payload = req.encode().map_err(|e| Refusal::Silent(e.to_string()))?;
        let tag = self.sign(&key, &payload);
        query(&self.inner.session, &key, payload, Some(tag), COMMAND_TIMEOUT).await
    }

    /// A command that must be accepted: its refusal is an error.
    pub async fn must(&self, command: Command) -> Result<(), Refusal> {
        let r = self.command(command).await?;
        if r.ok { Ok(()) } else { Err(Refusal::of_reply(&r)) }
    }

    /// `cmd/program`, signed: check a program, or check and run it.
    pub async fn program(
        &self,
        name: &str,
        text: &str,
        check_only: bool,
        timeout: Duration,
    ) -> Result<ProgramReply, Refusal> {
        let key = keys::cmd(&self.inner.robot, "program");
        let req = ProgramRequest {
            v: VERSION,
            lease: Some(self.inner.lease.clone()),
            seq: Some(self.next_seq()),
            name: name.into(),
            text: text.into(),
            check_only,
        };
        let payload = encode(&req).map_err(|e| Refusal::Silent(e.to_string()))?;
        let tag = self.sign(&key, &payload);
        query(&self.inner.session, &key, payload, Some(tag), timeout).await
    }

    async fn publish<M: Message>(&self, key: String, m: &M) -> Result<(), Refusal> {
        let payload = encode(m).map_err(|e| Refusal::Silent(e.to_string()))?;
        let tag = self.sign(&key, &payload);
        self.inner
            .session
            .put(&key, payload)
            .attachment(tag.into_bytes())
            .encoding(encoding::<M>())
            .await
            .map_err(|e| Refusal::Silent(format!("zenoh: {e}")))
    }

    /// One joint set-point of the stream (`stream/joints`).
    pub async fn put_joints(&self, q: &[f64]) -> Result<(), Refusal> {
        self.joint_setpoint(q, false).await
    }

    /// The last joint set-point of the stream: the controller reaches it and holds it,
    /// back in standby — the stream ends without a stop, however late the next message.
    pub async fn put_last_joints(&self, q: &[f64]) -> Result<(), Refusal> {
        self.joint_setpoint(q, true).await
    }

    async fn joint_setpoint(&self, q: &[f64], end: bool) -> Result<(), Refusal> {
        let m = JointSetpointMsg {
            v: VERSION,
            lease: self.inner.lease.clone(),
            seq: self.next_seq(),
            joints: q.to_vec(),
            end,
        };
        self.publish(keys::stream_joints(&self.inner.robot), &m).await
    }

    /// One flange pose of the Cartesian stream (`stream/pose`).
    pub async fn put_pose(&self, pose: PoseMsg) -> Result<(), Refusal> {
        self.pose_setpoint(pose, false).await
    }

    /// The last pose of the Cartesian stream: once its solution is delivered the
    /// controller holds it, back in standby — the stream ends without a stop.
    pub async fn put_last_pose(&self, pose: PoseMsg) -> Result<(), Refusal> {
        self.pose_setpoint(pose, true).await
    }

    async fn pose_setpoint(&self, pose: PoseMsg, end: bool) -> Result<(), Refusal> {
        let m = PoseSetpointMsg { v: VERSION, lease: self.inner.lease.clone(), seq: self.next_seq(), pose, end };
        self.publish(keys::stream_pose(&self.inner.robot), &m).await
    }

    /// One twist (`teleop/twist`).
    pub async fn put_twist(&self, linear_m_s: [f64; 3], angular_rad_s: [f64; 3]) -> Result<(), Refusal> {
        let m = TwistMsg {
            v: VERSION,
            lease: self.inner.lease.clone(),
            seq: self.next_seq(),
            linear_m_s,
            angular_rad_s,
            joints_rad_s: None,
        };
        self.publish(keys::teleop_twist(&self.inner.robot), &m).await
    }

    /// Publishes a joint jog on `teleop/twist`: the joints' velocities (rad/s). Publish at
    /// 20 Hz or more while jogging; zeros (or silence) end the jog on the joints reached.
    pub async fn put_joint_jog(&self, joints_rad_s: [f64; 6]) -> Result<(), Refusal> {
        let m = TwistMsg {
            v: VERSION,
            lease: self.inner.lease.clone(),
            seq: self.next_seq(),
            linear_m_s: [0.0; 3],
            angular_rad_s: [0.0; 3],
            joints_rad_s: Some(joints_rad_s),
        };
        self.publish(keys::teleop_twist(&self.inner.robot), &m).await
    }

    async fn lease_action(&self, action: LeaseAction, ttl_ms: Option<f64>) -> Result<LeaseReply, Refusal> {
        lease_action(&self.inner, action, ttl_ms).await
    }

    /// Hands control over: the ticket another client redeems with [`Control::redeem`]
    /// within 10 s; control stays here until then.
    pub async fn hand_over(&self) -> Result<String, Refusal> {
        let r = self.lease_action(LeaseAction::HandOver, None).await?;
        r.ticket.ok_or_else(|| Refusal::Silent("the hand-over reply has no ticket".into()))
    }

    /// Gives control back.
    pub async fn release(self) -> Result<(), Refusal> {
        self.beat.abort();
        self.lease_action(LeaseAction::Release, None).await.map(|_| ())
    }
}

async fn lease_action(inner: &Inner, action: LeaseAction, ttl_ms: Option<f64>) -> Result<LeaseReply, Refusal> {
    let key = keys::cmd(&inner.robot, "lease");
    let seq = inner.seq.fetch_add(1, Ordering::AcqRel);
    let req = LeaseRequest::signed(action, &inner.lease, seq, ttl_ms);
    let payload = encode(&req).map_err(|e| Refusal::Silent(e.to_string()))?;
    let tag = inner.secret.sign(&key, &payload);
    query(&inner.session, &key, payload, Some(tag), COMMAND_TIMEOUT).await
}

/// Renews the lease at four times its rate; a refusal ends it (control lost), silence
/// does not (the next beat may get through before the lease lapses).
async fn heartbeat(inner: Arc<Inner>) {
    let period = Duration::from_secs_f64((inner.ttl_ms * 0.25e-3).max(0.005));
    let mut t = tokio::time::interval(period);
    t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    t.tick().await;
    loop {
        t.tick().await;
        if let Err(Refusal::Refused { .. }) = lease_action(&inner, LeaseAction::Heartbeat, Some(inner.ttl_ms)).await {
            inner.lost.store(true, Ordering::Release);
            let _ = inner.lost_tx.send(true);
            return;
        }
    }
}
