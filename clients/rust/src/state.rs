//! The controller's state as a client sees it: the newest [`StateMsg`], typed.

use std::time::{Duration, Instant};

use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::StateMsg;

/// The newest state of one robot, kept by a subscriber task (stopped when dropped).
pub struct StateWatch {
    rx: tokio::sync::watch::Receiver<Option<(StateMsg, Instant)>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for StateWatch {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl StateWatch {
    /// Subscribes to `robot`'s state.
    pub async fn new(s: &zenoh::Session, robot: &str) -> Result<Self, crate::Refusal> {
        let sub = s
            .declare_subscriber(keys::state(robot))
            .await
            .map_err(|e| crate::Refusal::Silent(format!("zenoh: {e}")))?;
        let (tx, rx) = tokio::sync::watch::channel(None);
        let task = tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                    let _ = tx.send(Some((m, Instant::now())));
                }
            }
        });
        Ok(Self { rx, task })
    }

    /// The newest state, if one came.
    pub fn latest(&self) -> Option<StateMsg> {
        self.rx.borrow().as_ref().map(|(m, _)| m.clone())
    }

    /// The newest state and how long ago it came.
    pub fn latest_with_age(&self) -> Option<(StateMsg, Duration)> {
        self.rx.borrow().as_ref().map(|(m, t)| (m.clone(), t.elapsed()))
    }

    /// Waits at most `timeout` for a state for which `pred` holds (checking the newest one
    /// first); `None` on timeout.
    pub async fn wait_for(&self, timeout: Duration, mut pred: impl FnMut(&StateMsg) -> bool) -> Option<StateMsg> {
        let mut rx = self.rx.clone();
        let found = tokio::time::timeout(timeout, rx.wait_for(|m| m.as_ref().is_some_and(|(m, _)| pred(m)))).await;
        match found {
            Ok(Ok(r)) => r.as_ref().map(|(m, _)| m.clone()),
            _ => None,
        }
    }

    /// The first state within `timeout`, or why there is none, in words.
    pub async fn first(&self, timeout: Duration) -> Result<StateMsg, String> {
        self.wait_for(timeout, |_| true).await.ok_or_else(|| {
            format!(
                "no controller state within {:.0} s: is `zenarm up` running (or --connect pointing at it)?",
                timeout.as_secs_f64()
            )
        })
    }

    /// Waits until `pred` holds (for `what`); a latched stop on the way is an error naming
    /// its cause, and so is the end of `timeout`.
    pub async fn until(
        &self,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&StateMsg) -> bool,
    ) -> Result<StateMsg, String> {
        let found = self.wait_for(timeout, |m| m.state.latched.is_some() || pred(m)).await;
        match found {
            Some(m) if pred(&m) => Ok(m),
            Some(m) => Err(format!(
                "the robot stopped while waiting for {what}: {}",
                m.state.latched.map(|l| l.words).unwrap_or_default()
            )),
            None => Err(format!("timed out waiting for {what}")),
        }
    }

    /// A receiver of the newest state (with its arrival).
    pub fn receiver(&self) -> tokio::sync::watch::Receiver<Option<(StateMsg, Instant)>> {
        self.rx.clone()
    }

    /// Waits for the next state message newer than now.
    pub async fn next(&self, timeout: Duration) -> Option<StateMsg> {
        let mut rx = self.rx.clone();
        rx.mark_unchanged();
        match tokio::time::timeout(timeout, rx.changed()).await {
            Ok(Ok(())) => rx.borrow().as_ref().map(|(m, _)| m.clone()),
            _ => None,
        }
    }
}
