//! `zenarm netem`: the impairment proxy (the `zenarm-netem` crate) between two loopback
//! endpoints, for trying a link before using it.

use anyhow::{Context, Result, bail};

use crate::cli::{NetemArgs, ProtocolArg};

fn ms_pair(s: &str, what: &str) -> Result<(std::time::Duration, std::time::Duration)> {
    let (a, b) = s.split_once(':').with_context(|| format!("{what} `{s}`: expected `A:B` in milliseconds"))?;
    let p = |v: &str| -> Result<std::time::Duration> {
        let x: f64 = v.trim().parse().with_context(|| format!("{what} `{s}`: `{v}` is not a number"))?;
        if !(x.is_finite() && (0.0..=3_600_000.0).contains(&x)) {
            bail!("{what} `{s}`: `{v}` must be in [0, 3600000] ms");
        }
        Ok(std::time::Duration::from_secs_f64(x * 1e-3))
    };
    Ok((p(a)?, p(b)?))
}

pub(crate) fn netem(protocol: ProtocolArg, a: &NetemArgs) -> Result<()> {
    use zenarm_netem::{self as netem, Impairment};
    for (what, addr) in [("--listen", a.listen), ("--upstream", a.upstream)] {
        if !addr.ip().is_loopback() {
            bail!("{what} {addr}: the impairment proxy joins loopback endpoints only");
        }
    }
    for (what, v) in [("--delay-ms", a.delay_ms), ("--jitter-ms", a.jitter_ms), ("--tcp-stall-ms", a.tcp_stall_ms)] {
        if !(v.is_finite() && (0.0..=3_600_000.0).contains(&v)) {
            bail!("{what} must be in [0, 3600000] ms, got {v}");
        }
    }
    let imp = Impairment {
        delay: std::time::Duration::from_secs_f64(a.delay_ms * 1e-3),
        jitter: std::time::Duration::from_secs_f64(a.jitter_ms * 1e-3),
        loss: a.loss,
        burst: a.burst,
        tcp_stall: std::time::Duration::from_secs_f64(a.tcp_stall_ms * 1e-3),
        bandwidth_bps: a.bandwidth_kbps.map(|k| k * 1000),
        reorder: a.reorder,
        outages: a.outage.iter().map(|o| ms_pair(o, "--outage")).collect::<Result<_>>()?,
        flap: a.flap.as_deref().map(|f| ms_pair(f, "--flap")).transpose()?,
        seed: a.seed,
    };
    imp.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let (proxy, name) = match protocol {
        ProtocolArg::Udp => (netem::udp(a.listen, a.upstream, imp)?, "udp"),
        ProtocolArg::Tcp => (netem::tcp(a.listen, a.upstream, imp)?, "tcp"),
    };
    outln!("zenarm netem {name}: {} → {} (Ctrl-C stops)", proxy.addr(), a.upstream);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let mut tick = tokio::time::interval(std::time::Duration::from_secs(5));
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                _ = tick.tick() => {
                    use std::sync::atomic::Ordering::Relaxed;
                    let s = proxy.stats();
                    outln!(
                        "  delivered {}, dropped {}, stalled {}, longest queue {}",
                        s.delivered.load(Relaxed), s.dropped.load(Relaxed), s.stalled.load(Relaxed), s.max_queue.load(Relaxed)
                    );
                }
            }
        }
    });
    Ok(())
}
