//! What can go wrong bringing the bus up.

/// Errors bringing the bus up.
#[derive(Debug, thiserror::Error)]
pub enum EthercatError {
    /// The network interface could not be opened.
    #[error("EtherCAT interface {interface}: {reason}")]
    Interface {
        /// The interface.
        interface: String,
        /// Why.
        reason: String,
    },
    /// The MainDevice failed (discovery, a state transition, a mailbox transfer).
    #[error("EtherCAT: {0}")]
    Bus(String),
    /// The bus does not hold what the robot needs.
    #[error("EtherCAT: {0}")]
    Config(String),
}
