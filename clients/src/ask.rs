//! One query to a zenarm node and its answer: the typed reply, or why there is none. Every
//! client of the command line (commands, leases, programs, the pendant) asks through this.

use std::time::Duration;

use zenarm_wire::codec::decode;
use zenarm_wire::msg::CommandReply;

/// Why a query has no reply of the type asked for.
#[derive(Debug)]
pub(crate) enum Refusal {
    /// The node answered with a refusal (a [`CommandReply`]): its words.
    Refused(String),
    /// Nobody answered, or the answer was unreadable: what happened, with the key.
    Silent(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Refused(m) | Refusal::Silent(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Refusal {}

/// Asks `key` with `payload`, waiting at most `timeout`; the first reply decoded as `T`,
/// or as the node's refusal.
pub(crate) async fn query<T: zenarm_wire::Message>(
    s: &zenoh::Session,
    key: String,
    payload: Vec<u8>,
    timeout: Duration,
) -> Result<T, Refusal> {
    let replies =
        s.get(&key).payload(payload).timeout(timeout).await.map_err(|e| Refusal::Silent(format!("zenoh: {e}")))?;
    let r = replies
        .recv_async()
        .await
        .map_err(|_| Refusal::Silent(format!("no controller answered on {key}: is it running?")))?;
    let sample = r.result().map_err(|_| Refusal::Silent(format!("{key}: an error reply")))?;
    let bytes = sample.payload().to_bytes();
    match decode::<T>(&bytes) {
        Ok(t) => Ok(t),
        Err(e) => match decode::<CommandReply>(&bytes) {
            Ok(c) => Err(Refusal::Refused(c.message.unwrap_or_else(|| "refused".into()))),
            Err(_) => Err(Refusal::Silent(format!("{key}: an unreadable reply ({e})"))),
        },
    }
}

/// A command (`cmd/<verb>`) answered with a [`CommandReply`], ok or not.
pub(crate) async fn command(
    s: &zenoh::Session,
    robot: &str,
    verb: &str,
    req: &zenarm_wire::msg::CommandRequest,
) -> Result<CommandReply, Refusal> {
    query(s, zenarm_wire::keys::cmd(robot, verb), zenarm_wire::codec::encode(req), Duration::from_secs(3)).await
}
