//! Runs `src/cli_bench.rs` without the `motiongen` binary (until `motiongen bench` is wired):
//!
//! ```text
//! cargo bench --bench step_deadline -- step [--json]
//! cargo bench --bench step_deadline -- deadline [--seconds N] [--load] [--json]
//! ```
//! Without a mode (plain `cargo bench`) it runs `step`. No criterion: each controller runs once
//! over its whole trajectory and every step is timed (see the module docs of `cli_bench`).

#[path = "../src/cli_bench.rs"]
mod cli_bench;

use std::process::ExitCode;

fn main() -> ExitCode {
    // cargo passes `--bench`; anything else is ours.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let json = args.iter().any(|a| a == "--json");
    let mode = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .map(String::as_str);
    let r = match mode.unwrap_or("step") {
        "step" => cli_bench::bench_step(json),
        "deadline" => {
            let seconds = args
                .iter()
                .position(|a| a == "--seconds")
                .and_then(|i| args.get(i + 1))
                .map(|s| s.parse::<f64>().map_err(|e| format!("--seconds: {e}")))
                .transpose();
            match seconds {
                Ok(s) => cli_bench::bench_deadline(
                    s.unwrap_or(10.0),
                    args.iter().any(|a| a == "--load"),
                    json,
                ),
                Err(e) => Err(e),
            }
        }
        "parse-cyclictest" => {
            // Parse cyclictest output given on stdin (checks the parser on real output).
            let mut text = String::new();
            std::io::Read::read_to_string(&mut std::io::stdin(), &mut text)
                .map_err(|e| e.to_string())
                .and_then(|_| cli_bench::parse_cyclictest(&text))
                .map(|s| println!("{s:?}"))
        }
        other => Err(format!("unknown mode '{other}': step | deadline")),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
