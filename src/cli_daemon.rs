//! Daemon-side subcommands (check --config for now).

use crate::cli_offline::CliResult;
use std::path::Path;

pub fn check_config(p: &Path) -> CliResult {
    let cfg = motiongen_daemon::config::load(p).map_err(|e| e.to_string())?;
    println!("{}: ok — {cfg:?}", p.display());
    Ok(())
}
