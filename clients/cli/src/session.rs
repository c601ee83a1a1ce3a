//! A command's zenoh session, opened from `--connect` or `--zenoh-config`.

use anyhow::Result;

use crate::cli::ConnectArgs;

/// Runs `f` with a zenoh session opened from `--connect` or `--zenoh-config` (the client
/// library's configuration), then closes the session.
pub(crate) fn with_session<F, Fut>(at: ConnectArgs, f: F) -> Result<()>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = Result<()>>,
{
    let net = zenarm_client::NetConfig::client(at.connect.as_deref(), at.zenoh_config.as_deref());
    let tls = at.tls.get();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let s = net.open_with(tls.as_ref()).await?;
        let r = f(s.clone()).await;
        let _ = s.close().await;
        r
    })
}
