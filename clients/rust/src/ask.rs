//! One query to a zenarm node and its answer: the typed reply, or why there is none. Every
//! client (commands, leases, programs, the pendant, the bridge) asks through this.

use std::time::Duration;

use zenarm_wire::codec::{Message, decode, encoding_of};
use zenarm_wire::msg::{CommandReply, ErrorReply};

/// Why a query has no reply of the type asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// The node answered with a refusal: its code (`not-holder`, `too-large`, …) and words.
    Refused {
        /// The refusal's code.
        code: String,
        /// Its words.
        message: String,
    },
    /// Nobody answered, or the answer was unreadable: what happened, with the key.
    Silent(String),
}

impl Refusal {
    /// The refusal's code, if the node gave one.
    pub fn code(&self) -> Option<&str> {
        match self {
            Refusal::Refused { code, .. } => Some(code),
            Refusal::Silent(_) => None,
        }
    }

    /// A refusal of the node's reply.
    pub fn of_reply(r: &CommandReply) -> Self {
        Refusal::Refused {
            code: r.code.clone().unwrap_or_else(|| "refused".into()),
            message: r.message.clone().unwrap_or_else(|| "refused".into()),
        }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Refused { message, .. } | Refusal::Silent(message) => f.write_str(message),
        }
    }
}

impl std::error::Error for Refusal {}

/// How long a command may take to be answered.
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(3);

/// Asks `key` with `payload` (and an optional attachment, a signature), waiting at most
/// `timeout`; the first reply decoded as `T`, or as the node's refusal (a
/// [`CommandReply`] with `ok: false`, or a zenoh error reply with an [`ErrorReply`]).
pub async fn query<T: Message>(
    s: &zenoh::Session,
    key: &str,
    payload: Vec<u8>,
    attachment: Option<String>,
    timeout: Duration,
) -> Result<T, Refusal> {
    // A kinematics node serves its clients in turn, each known by this parameter (the
    // session's id): one client's flood costs another a turn, not its place.
    let selector =
        if key.contains("/kin/") && !key.contains('?') { format!("{key}?client={}", s.zid()) } else { key.to_string() };
    let mut get = s.get(selector).payload(payload).timeout(timeout);
    if let Some(a) = attachment {
        get = get.attachment(a.into_bytes());
    }
    let replies = get.await.map_err(|e| Refusal::Silent(format!("zenoh: {e}")))?;
    let r = tokio::time::timeout(timeout + Duration::from_millis(100), replies.recv_async())
        .await
        .ok()
        .and_then(Result::ok)
        .ok_or_else(|| Refusal::Silent(silence(key)))?;
    let sample = match r.result() {
        Ok(s) => s,
        Err(e) => {
            let bytes = e.payload().to_bytes();
            return Err(match decode::<ErrorReply>(&bytes) {
                Ok(m) => Refusal::Refused { code: m.code.as_str().into(), message: m.message },
                Err(_) => Refusal::Silent(format!("{key}: an error reply")),
            });
        }
    };
    let bytes = sample.payload().to_bytes();
    match decode::<T>(&bytes) {
        Ok(t) => Ok(t),
        Err(e) => match decode::<CommandReply>(&bytes) {
            Ok(c) if !c.ok => Err(Refusal::of_reply(&c)),
            _ => Err(Refusal::Silent(format!("{key}: an unreadable reply ({e})"))),
        },
    }
}

/// What the silence of `key` means, in words.
fn silence(key: &str) -> String {
    let who = if key.contains("/cmd/") {
        "no controller"
    } else if key.contains("/kin/") {
        "no kinematics node"
    } else if key.ends_with("/io/sim") {
        "no simulated safety I/O"
    } else {
        "nobody"
    };
    format!("{who} answered on {key}: is it running?")
}

/// Asks `key` with the message `m`.
pub async fn ask<Q: Message, T: Message>(
    s: &zenoh::Session,
    key: &str,
    m: &Q,
    timeout: Duration,
) -> Result<T, Refusal> {
    let payload = zenarm_wire::codec::encode(m).map_err(|e| Refusal::Silent(format!("{key}: {e}")))?;
    query(s, key, payload, None, timeout).await
}

/// The zenoh encoding of a message type.
pub fn encoding<M: Message>() -> zenoh::bytes::Encoding {
    zenoh::bytes::Encoding::from(encoding_of::<M>())
}
