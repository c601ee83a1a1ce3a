//! zenoh configuration built by zenarm.
//!
//! zenoh's defaults scout by UDP multicast (224.0.0.224) and listen on every interface;
//! every configuration built here turns multicast scouting off and listens on loopback
//! unless the user gives other endpoints (or a configuration file of their own).

use std::path::PathBuf;

use crate::NodeError;

/// Where a node listens and what it connects to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetConfig {
    /// Listen endpoints, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A zenoh configuration file (JSON5) used instead of the settings above.
    pub config_file: Option<PathBuf>,
}

/// The default listen endpoint of `zenarm up` and the nodes.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

impl Default for NetConfig {
    fn default() -> Self {
        Self { listen: vec![DEFAULT_LISTEN.into()], connect: vec![], config_file: None }
    }
}

impl NetConfig {
    /// A client that only connects (listens nowhere).
    pub fn connect_to(endpoint: impl Into<String>) -> Self {
        Self { listen: vec![], connect: vec![endpoint.into()], config_file: None }
    }

    /// The zenoh configuration.
    pub fn to_zenoh(&self) -> Result<zenoh::Config, NodeError> {
        if let Some(p) = &self.config_file {
            return zenoh::Config::from_file(p).map_err(|e| NodeError::Zenoh(format!("{}: {e}", p.display())));
        }
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v).map_err(|e| NodeError::Zenoh(format!("{k}: {e}")))
        };
        set(&mut c, "mode", "\"peer\"".into())?;
        set(&mut c, "scouting/multicast/enabled", "false".into())?;
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        set(&mut c, "listen/endpoints", list(&self.listen))?;
        set(&mut c, "connect/endpoints", list(&self.connect))?;
        Ok(c)
    }
}

/// A free TCP port on 127.0.0.1 (bind to port 0, read it, release it) — for tests and
/// for `zenarm up --listen auto`.
pub fn free_loopback_port() -> std::io::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}
