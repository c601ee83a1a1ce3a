//! # zenarm-nodes
//!
//! The zenoh nodes of zenarm: the kinematics node (requests decoded with `zenarm-wire`, the
//! library called, the replies encoded), the controller node around the controller core
//! (its rooms without zenoh say so, `docs/architecture.md`) and the simulated safety I/O.
//! Session, sockets and shutdown are handed in, so the tests run real zenoh sessions on
//! loopback with free ports. The zenoh configuration and the messages' encodings are the
//! client library's (`zenarm-client`), so that nodes and clients cannot differ in them.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`net`] | zenoh configuration (from the client library): peer mode, multicast scouting off, loopback by default |
//! | [`controller_node`] | the controller node: state, commands, control lease, remote IK |
//! | [`kinematics_node`] | the kinematics node: fk, ik, ik_batch queryables (bounded work) and its liveliness token |
//! | [`safety_io`] | the simulated safety I/O: publishes the inputs cyclically, changed through `io/sim` |

pub mod controller_node;
pub mod kinematics_node;
pub mod safety_io;

pub use zenarm_client::net;

/// Errors of the nodes.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NodeError {
    /// zenoh refused something (open, declare, config).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A name is not a valid key-expression chunk.
    #[error("invalid name `{0}`: use letters, digits, `-` and `_`")]
    Name(String),
    /// The robot model does not fit the solver.
    #[error("model: {0}")]
    Model(String),
    /// The drives could not be brought up (an EtherCAT bus: interface, discovery, OP).
    #[error("drives: {0}")]
    Drives(String),
}

impl From<zenarm_client::net::NetError> for NodeError {
    fn from(e: zenarm_client::net::NetError) -> Self {
        NodeError::Zenoh(e.0)
    }
}

impl From<zenoh::Error> for NodeError {
    fn from(e: zenoh::Error) -> Self {
        NodeError::Zenoh(e.to_string())
    }
}
