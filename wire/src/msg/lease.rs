//! `cmd/lease`: the single point of control (ISO 10218-1, 5.3.5) — acquire, heartbeat,
//! release and hand-over of the control lease. Identity rules in [`crate::auth`].

use serde::{Deserialize, Serialize};

use super::{message, number_if_present, v_default};
use crate::auth::valid_lease_id;
use crate::codec::{DecodeError, check_name, check_range};
use crate::limits::{MAX_LEASE_TTL_MS, MIN_LEASE_TTL_MS};

/// `cmd/lease` request. Each action takes its own fields; a field of another action is an
/// error:
/// - `acquire {client, ttl_ms?, ticket?}` — unsigned; refused while another lease is held
///   (whatever `client` says), unless `ticket` is a hand-over ticket of the holder;
/// - `heartbeat {lease, seq, ttl_ms?}`, `release {lease, seq}`, `hand-over {lease, seq}` —
///   signed with the lease's secret (attachment, [`crate::auth`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// `acquire`, `heartbeat`, `release` or `hand-over`.
    pub action: LeaseAction,
    /// `acquire`: a name for people ("controlled by …"; at most 64 bytes). Never an identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client: Option<String>,
    /// The lease id (`heartbeat`, `release`, `hand-over`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lease: Option<String>,
    /// The signed message's sequence number (`heartbeat`, `release`, `hand-over`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    /// How long the lease lives without a heartbeat (ms; default 500, in [20, 5000]).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub ttl_ms: Option<f64>,
    /// `acquire`: a hand-over ticket from the holder (32 hex digits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ticket: Option<String>,
}

impl LeaseRequest {
    /// An `acquire` as `client`.
    pub fn acquire(client: &str, ttl_ms: f64) -> Self {
        Self {
            v: super::VERSION,
            action: LeaseAction::Acquire,
            client: Some(client.into()),
            lease: None,
            seq: None,
            ttl_ms: Some(ttl_ms),
            ticket: None,
        }
    }

    /// A signed action (`heartbeat`, `release`, `hand-over`) of lease `lease`.
    pub fn signed(action: LeaseAction, lease: &str, seq: u64, ttl_ms: Option<f64>) -> Self {
        Self {
            v: super::VERSION,
            action,
            client: None,
            lease: Some(lease.into()),
            seq: Some(seq),
            ttl_ms,
            ticket: None,
        }
    }
}

fn check_lease(r: &LeaseRequest) -> Result<(), DecodeError> {
    let foreign = |field: &str| {
        Err(DecodeError::Malformed {
            message: format!("unknown field `{field}` for action `{}`", r.action.as_str()),
            line: 1,
            column: 1,
        })
    };
    let missing = |field: &str| Err(DecodeError::invalid(field, format!("`{}` needs `{field}`", r.action.as_str())));
    if let Some(t) = r.ttl_ms {
        check_range("ttl_ms", t, MIN_LEASE_TTL_MS, MAX_LEASE_TTL_MS, false, "MIN_LEASE_TTL_MS..MAX_LEASE_TTL_MS")?;
    }
    match r.action {
        LeaseAction::Acquire => {
            if r.lease.is_some() {
                return foreign("lease");
            }
            if r.seq.is_some() {
                return foreign("seq");
            }
            let Some(c) = &r.client else { return missing("client") };
            check_name("client", c)?;
            if c.trim().is_empty() {
                return Err(DecodeError::invalid("client", "must name the client"));
            }
            if let Some(t) = &r.ticket {
                if crate::auth::Secret::from_hex(t).is_none() {
                    return Err(DecodeError::invalid("ticket", "must be 32 hex digits"));
                }
            }
        }
        LeaseAction::Heartbeat | LeaseAction::Release | LeaseAction::HandOver => {
            if r.client.is_some() {
                return foreign("client");
            }
            if r.ticket.is_some() {
                return foreign("ticket");
            }
            if r.action != LeaseAction::Heartbeat && r.ttl_ms.is_some() {
                return foreign("ttl_ms");
            }
            let Some(l) = &r.lease else { return missing("lease") };
            if !valid_lease_id(l) {
                return Err(DecodeError::invalid("lease", "must be 16 lowercase hex digits"));
            }
            if r.seq.is_none() {
                return missing("seq");
            }
        }
    }
    Ok(())
}

/// Lease actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaseAction {
    /// Take control.
    Acquire,
    /// Keep it.
    Heartbeat,
    /// Give it back.
    Release,
    /// Give it to another client: the reply carries a one-time ticket for its `acquire`.
    HandOver,
}

impl LeaseAction {
    /// The action as on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            LeaseAction::Acquire => "acquire",
            LeaseAction::Heartbeat => "heartbeat",
            LeaseAction::Release => "release",
            LeaseAction::HandOver => "hand-over",
        }
    }
}

/// `cmd/lease` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseReply {
    /// Version.
    pub v: u32,
    /// The lease id (16 hex digits, random): it goes with every signed message.
    pub lease: String,
    /// The holder's name.
    pub holder: String,
    /// Time to live (ms; 0 after a release).
    pub ttl_ms: f64,
    /// `acquire` only: the lease's secret (32 hex digits). Keep it; it is never sent again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
    /// `hand-over` only: the ticket another client redeems with `acquire {ticket}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ticket: Option<String>,
}

message!(request LeaseRequest, crate::limits::MAX_REQUEST_BYTES, check_lease);
message!(LeaseReply);
