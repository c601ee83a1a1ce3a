//! `cargo run --release -p zenarm-tests --bin network-report`: runs the scenario suite of
//! `docs/network.md` (loopback only, about two minutes) and prints its tables; exits with
//! an error if any scenario fails its assertions. `--json` prints the outcomes as JSON.

use zenarm_tests::scenarios;

fn main() -> std::process::ExitCode {
    let json = std::env::args().any(|a| a == "--json");
    let Ok(rt) = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() else {
        eprintln!("cannot start the runtime");
        return std::process::ExitCode::FAILURE;
    };
    let mut outcomes = Vec::new();
    let mut failures = Vec::new();
    let only = std::env::var("ZENARM_SCENARIO").ok();
    for s in scenarios::suite() {
        if only.as_deref().is_some_and(|o| !format!("{} {}", s.name, s.lookahead_ms).contains(o)) {
            continue;
        }
        eprintln!("scenario: {} ({:?}, look-ahead {} ms) …", s.name, s.pair, s.lookahead_ms);
        match rt.block_on(scenarios::run(&s)) {
            Ok(o) => {
                if let Err(e) = o.check() {
                    failures.push(e);
                }
                outcomes.push(o);
            }
            Err(e) => failures.push(format!("{}: {e}", s.name)),
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&outcomes).unwrap_or_default());
    } else {
        print!("{}", scenarios::table(&outcomes));
    }
    for f in &failures {
        eprintln!("FAILED: {f}");
    }
    if failures.is_empty() { std::process::ExitCode::SUCCESS } else { std::process::ExitCode::FAILURE }
}
