//! zenoh configuration built by zenarm.
//!
//! zenoh's defaults scout by UDP multicast (224.0.0.224) and listen on every interface;
//! every configuration built here turns multicast scouting off and listens on loopback
//! unless the user gives other endpoints (or a configuration file of their own).

use std::path::PathBuf;

use zenarm_wire::limits::ZENOH_MAX_MESSAGE_BYTES;

/// How long an incoming link may take for zenoh's handshake (ms) before it is closed
/// (zenoh's `transport/unicast/accept_timeout`; its default is 10 000). A link that opened
/// TCP and says nothing holds a place among the pending ones this long: 2 s is ample for a
/// handshake over a WLAN and frees a place a fifth as late.
pub const ACCEPT_TIMEOUT_MS: u64 = 2_000;

/// Incoming links in their handshake at once, at most (zenoh's
/// `transport/unicast/accept_pending`; its default is 100). zenoh *closes* a new link while
/// this many are pending: with the default, 100 half-open TCP connections kept out every new
/// session — `stop` included — for their 10 s each. 1024 pending places, each freed within
/// [`ACCEPT_TIMEOUT_MS`], keep a new session's way open against hundreds held open
/// (docs/reliability.md, "Admission").
pub const ACCEPT_PENDING: usize = 1024;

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

    /// A client of `connect` (an endpoint) or of a configuration file: what `--connect`
    /// and `--zenoh-config` give every command line client. Without either, the default
    /// endpoint of `zenarm up`.
    pub fn client(connect: Option<&str>, config_file: Option<&std::path::Path>) -> Self {
        Self {
            listen: vec![],
            connect: vec![connect.unwrap_or(DEFAULT_LISTEN).to_string()],
            config_file: config_file.map(std::path::Path::to_path_buf),
        }
    }

    /// The zenoh configuration: peer mode, multicast scouting off, zenoh's defragmentation
    /// limit at [`ZENOH_MAX_MESSAGE_BYTES`] (its default, 1 GiB, is what a peer could make
    /// it allocate), the admission of incoming links at [`ACCEPT_PENDING`] and
    /// [`ACCEPT_TIMEOUT_MS`]. A configuration file is taken as it is, with the same limits
    /// where the file sets none.
    pub fn to_zenoh(&self) -> Result<zenoh::Config, NetError> {
        let limit = ZENOH_MAX_MESSAGE_BYTES.to_string();
        let limits = [
            ("max_message_size", "transport/link/rx/max_message_size", limit.clone()),
            ("accept_timeout", "transport/unicast/accept_timeout", ACCEPT_TIMEOUT_MS.to_string()),
            ("accept_pending", "transport/unicast/accept_pending", ACCEPT_PENDING.to_string()),
        ];
        if let Some(p) = &self.config_file {
            let mut c = zenoh::Config::from_file(p).map_err(|e| NetError(format!("{}: {e}", p.display())))?;
            let text = std::fs::read_to_string(p).unwrap_or_default();
            for (name, key, value) in &limits {
                if !text.contains(name) {
                    c.insert_json5(key, value).map_err(|e| NetError(format!("{}: {e}", p.display())))?;
                }
            }
            return Ok(c);
        }
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v).map_err(|e| NetError(format!("{k}: {e}")))
        };
        set(&mut c, "mode", "\"peer\"".into())?;
        set(&mut c, "scouting/multicast/enabled", "false".into())?;
        for (_, key, value) in limits {
            set(&mut c, key, value)?;
        }
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        set(&mut c, "listen/endpoints", list(&self.listen))?;
        set(&mut c, "connect/endpoints", list(&self.connect))?;
        Ok(c)
    }

    /// The same configuration in zenoh's **router** mode: the hub of a deployment that
    /// carries every client's traffic (`zenarm router`, docs/deploy.md). A configuration
    /// file is taken as it is (its `mode` included), with the message limit as above.
    pub fn to_zenoh_router(&self) -> Result<zenoh::Config, NetError> {
        let mut c = self.to_zenoh()?;
        if self.config_file.is_none() {
            c.insert_json5("mode", "\"router\"").map_err(|e| NetError(format!("mode: {e}")))?;
        }
        Ok(c)
    }

    /// Opens a zenoh session with this configuration.
    pub async fn open(&self) -> Result<zenoh::Session, NetError> {
        self.open_with(None).await
    }

    /// Opens a zenoh session with this configuration, over TLS when given ([`Tls::apply`]).
    pub async fn open_with(&self, tls: Option<&Tls>) -> Result<zenoh::Session, NetError> {
        let mut c = self.to_zenoh()?;
        if let Some(t) = tls {
            c = t.apply(c)?;
        }
        zenoh::open(c).await.map_err(|e| NetError(format!("zenoh: {e}")))
    }
}

/// TLS on every link of a session (docs/deploy.md, "TLS"): the certificates of one
/// deployment in a directory — `ca.pem` (the deployment's own certificate authority), for a
/// node that listens `server.pem` and `server.key`, for one that connects with mutual TLS
/// `client.pem` and `client.key` (`zenarm certs` writes them all).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tls {
    /// The directory of the files.
    pub dir: PathBuf,
    /// Mutual TLS: a listener accepts only clients with a certificate of the CA, and a
    /// client presents its own.
    pub mtls: bool,
}

impl Tls {
    fn file(&self, name: &str) -> Result<String, NetError> {
        let p = self.dir.join(name);
        if !p.is_file() {
            return Err(NetError(format!("TLS: {} is missing (zenarm certs writes it)", p.display())));
        }
        serde_json::to_string(&p.to_string_lossy()).map_err(|e| NetError(format!("TLS: {e}")))
    }

    /// `c` with TLS on every link: the CA every peer's certificate must chain to, the
    /// listener's certificate (when it listens), the client's (mutual TLS), and every
    /// `tcp/` endpoint of `listen` and `connect` made `tls/` (the same address and port).
    pub fn apply(&self, mut c: zenoh::Config) -> Result<zenoh::Config, NetError> {
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v).map_err(|e| NetError(format!("TLS: {k}: {e}")))
        };
        set(&mut c, "transport/link/tls/root_ca_certificate", self.file("ca.pem")?)?;
        let listens = tls_endpoints(&mut c, "listen/endpoints")?;
        tls_endpoints(&mut c, "connect/endpoints")?;
        if listens {
            set(&mut c, "transport/link/tls/listen_certificate", self.file("server.pem")?)?;
            set(&mut c, "transport/link/tls/listen_private_key", self.file("server.key")?)?;
        }
        // zenoh's one switch for both sides: a listener asks for a client certificate, a
        // client presents its own.
        set(&mut c, "transport/link/tls/enable_mtls", self.mtls.to_string())?;
        if self.mtls {
            set(&mut c, "transport/link/tls/connect_certificate", self.file("client.pem")?)?;
            set(&mut c, "transport/link/tls/connect_private_key", self.file("client.key")?)?;
        }
        Ok(c)
    }
}

/// Rewrites the `tcp/` endpoints under `key` (a list, or lists by mode) to `tls/`; whether
/// there is any endpoint there.
fn tls_endpoints(c: &mut zenoh::Config, key: &str) -> Result<bool, NetError> {
    let Ok(text) = c.get_json(key) else { return Ok(false) };
    let mut v: serde_json::Value = serde_json::from_str(&text).map_err(|e| NetError(format!("{key}: {e}")))?;
    let mut any = false;
    let mut fix = |l: &mut serde_json::Value| {
        if let Some(a) = l.as_array_mut() {
            for e in a.iter_mut() {
                if let Some(s) = e.as_str() {
                    any = true;
                    if let Some(rest) = s.strip_prefix("tcp/") {
                        *e = serde_json::Value::String(format!("tls/{rest}"));
                    }
                }
            }
        }
    };
    match &mut v {
        serde_json::Value::Object(m) => m.values_mut().for_each(&mut fix),
        l => fix(l),
    }
    c.insert_json5(key, &v.to_string()).map_err(|e| NetError(format!("{key}: {e}")))?;
    Ok(any)
}

/// A zenoh configuration or session that could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct NetError(pub String);

/// A free TCP port on 127.0.0.1 (bind to port 0, read it, release it) — for tests and
/// for `zenarm up --listen auto`.
pub fn free_loopback_port() -> std::io::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}
