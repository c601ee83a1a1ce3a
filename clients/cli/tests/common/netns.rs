//! Two network namespaces joined by a veth pair, for the tests that need a second host
//! (`netns.rs`) or a link of their own (`ethercat.rs`): created by the test, removed with
//! the processes started in them when it ends — addresses only inside them, never outside.

use std::process::{Child, Command, Stdio};

/// `ip <args>`, quietly; `true` when it succeeded.
pub fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// `zenarm <args>` inside the namespace `ns`.
pub fn zenarm_in(ns: &str, args: &[&str]) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, env!("CARGO_BIN_EXE_zenarm")]).args(args);
    c
}

/// The two namespaces, their ends of the veth pair, and the processes started in them.
pub struct Pair {
    /// The namespaces' names.
    pub names: [String; 2],
    /// The veth ends, `links[i]` inside `names[i]`.
    pub links: [String; 2],
    /// Killed (and waited for) before the namespaces go.
    pub children: Vec<Child>,
}

impl Pair {
    /// Namespaces `zarm-<tag>-<pid>` joined by veth ends `<dev><pid>`, both ends and both
    /// loopbacks up, each end given `addrs[i]` (a /24) when asked. `Err` says why the test
    /// skips: not root, no `ip`, or no namespace support.
    pub fn create(tags: [&str; 2], devs: [&str; 2], addrs: Option<[&str; 2]>) -> Result<Self, String> {
        let uid = Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
        let uid = uid.unwrap_or_default();
        if uid != "0" {
            return Err(format!("network namespaces need root (uid {uid:?})"));
        }
        if !ip(&["-V"]) {
            return Err("`ip` (iproute2) is not installed".into());
        }
        let id = std::process::id() % 10_000;
        let names = tags.map(|t| format!("zarm-{t}-{id}"));
        let links = devs.map(|d| format!("{d}{id}"));
        // Created before the first step, so a failing step removes what the others made.
        let pair = Pair { names, links, children: Vec::new() };
        let ([a, b], [va, vb]) = (&pair.names, &pair.links);
        let mut steps: Vec<Vec<String>> = vec![
            vec!["netns".into(), "add".into(), a.clone()],
            vec!["netns".into(), "add".into(), b.clone()],
            ["link", "add", va, "netns", a, "type", "veth", "peer", "name", vb, "netns", b].map(String::from).to_vec(),
        ];
        for (ns, dev, addr) in [(a, va, addrs.map(|x| x[0])), (b, vb, addrs.map(|x| x[1]))] {
            if let Some(addr) = addr {
                steps.push(["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev].map(String::from).to_vec());
            }
            steps.push(["-n", ns, "link", "set", dev, "up"].map(String::from).to_vec());
            steps.push(["-n", ns, "link", "set", "lo", "up"].map(String::from).to_vec());
        }
        for s in &steps {
            let args: Vec<&str> = s.iter().map(String::as_str).collect();
            if !ip(&args) {
                return Err(format!("`ip {}` failed (no namespace support here)", args.join(" ")));
            }
        }
        Ok(pair)
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for n in &self.names {
            ip(&["netns", "del", n]);
        }
    }
}

/// A test that needs root, namespaces or another tool skips: it says so on its output, and
/// into the file `ZENARM_SKIP_LOG` names when set (`.ci/run` lists them, and fails when it
/// runs as root and one skipped).
pub fn skip(test: &str, why: &str) {
    use std::io::Write;
    let line = format!("skipped: {test}: {why}");
    // Straight to the process's standard error, past the test harness's capture (which
    // hides a passing test's `eprintln!`): a plain `cargo test` shows the skip.
    let _ = writeln!(std::io::stderr().lock(), "{line}");
    if let Ok(path) = std::env::var("ZENARM_SKIP_LOG") {
        if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(path) {
            let _ = writeln!(f, "{line}");
        }
    }
}
