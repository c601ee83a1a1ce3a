//! `zenarm certs`: the certificates of a TLS deployment (docs/deploy.md, "TLS") — a
//! certificate authority of the deployment's own, a listener's certificate for its hosts,
//! and a client's for mutual TLS, written with `rcgen`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair, SanType};

/// Writes `name` in `dir` with `text`, readable by its owner only when `secret`; refuses to
/// overwrite.
fn put(dir: &Path, name: &str, text: &str, secret: bool) -> Result<()> {
    let p = dir.join(name);
    if p.exists() {
        bail!("{} exists: certs does not overwrite (remove it, or use another directory)", p.display());
    }
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(if secret { 0o600 } else { 0o644 });
    }
    let mut f = o.open(&p).with_context(|| format!("{}", p.display()))?;
    std::io::Write::write_all(&mut f, text.as_bytes()).with_context(|| format!("{}", p.display()))?;
    Ok(())
}

/// The validity of a certificate: from now for `days`.
fn validity(p: &mut CertificateParams, days: u32) {
    let now = time::OffsetDateTime::now_utc();
    p.not_before = now - time::Duration::minutes(5);
    p.not_after = now + time::Duration::days(i64::from(days));
}

/// `zenarm certs <dir> [--host h]… [--days n]`.
pub(crate) fn write(dir: &Path, hosts: &[String], days: u32) -> Result<()> {
    if !(1..=3650).contains(&days) {
        bail!("--days must be 1..=3650, got {days}");
    }
    let hosts: Vec<String> =
        if hosts.is_empty() { vec!["127.0.0.1".into(), "localhost".into()] } else { hosts.to_vec() };
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let sans = hosts
        .iter()
        .map(|h| match h.parse::<std::net::IpAddr>() {
            Ok(ip) => Ok(SanType::IpAddress(ip)),
            Err(_) => Ok(SanType::DnsName(h.clone().try_into().with_context(|| format!("host `{h}`"))?)),
        })
        .collect::<Result<Vec<_>>>()?;
    let mut ca = CertificateParams::default();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name.push(DnType::CommonName, "zenarm deployment CA");
    validity(&mut ca, days);
    let ca_key = KeyPair::generate()?;
    let ca_cert = ca.self_signed(&ca_key)?;
    let mut server = CertificateParams::default();
    server.subject_alt_names = sans;
    server.distinguished_name.push(DnType::CommonName, "zenarm listener");
    server.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    validity(&mut server, days);
    let server_key = KeyPair::generate()?;
    let server_cert = server.signed_by(&server_key, &ca_cert, &ca_key)?;
    let mut client = CertificateParams::default();
    client.distinguished_name.push(DnType::CommonName, "zenarm client");
    client.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
    validity(&mut client, days);
    let client_key = KeyPair::generate()?;
    let client_cert = client.signed_by(&client_key, &ca_cert, &ca_key)?;
    put(dir, "ca.pem", &ca_cert.pem(), false)?;
    put(dir, "ca.key", &ca_key.serialize_pem(), true)?;
    put(dir, "server.pem", &server_cert.pem(), false)?;
    put(dir, "server.key", &server_key.serialize_pem(), true)?;
    put(dir, "client.pem", &client_cert.pem(), false)?;
    put(dir, "client.key", &client_key.serialize_pem(), true)?;
    outln!(
        "wrote {}: ca.pem (the deployment's CA), server.pem/.key (for {}), client.pem/.key (mutual TLS); {days} days",
        dir.display(),
        hosts.join(", ")
    );
    outln!("  keep ca.key off the robot cell's machines; give each machine ca.pem and its own pair");
    Ok(())
}
