//! The systemd units in `systemd/`: `systemd-analyze verify` on both (the plain unit and the
//! template), plus the directives the daemon's real-time and shared-memory set-up depends on,
//! cross-checked against `config/motiongen.toml`. See docs/systemd.md.
//!
//! `systemd-analyze` comes from the Debian package `systemd`; if it is missing the test
//! installs it when running as root (CI) and fails with a clear message otherwise.
//! `verify` needs no running systemd: it loads the units into an offline manager. It checks
//! that ExecStart's binary exists and is executable, so the units are copied to a temp dir
//! with `/usr/local/bin/motiongen` replaced by this build's binary; nothing else changes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const INSTALLED_BIN: &str = "/usr/local/bin/motiongen";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

// ---------------------------------------------------------------------------------------------
// A minimal unit-file reader: (section, key, value) in file order, comments and `\`
// continuations handled. Enough for our own files; systemd itself is the real parser (verify).

struct Unit {
    name: String,
    entries: Vec<(String, String, String)>,
}

impl Unit {
    fn load(name: &str) -> Unit {
        let path = repo().join("systemd").join(name);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut entries = Vec::new();
        let mut section = String::new();
        let mut pending = String::new();
        for raw in text.lines() {
            let line = raw.trim();
            if pending.is_empty()
                && (line.is_empty() || line.starts_with('#') || line.starts_with(';'))
            {
                continue;
            }
            if let Some(cont) = line.strip_suffix('\\') {
                pending.push_str(cont);
                pending.push(' ');
                continue;
            }
            let full = std::mem::take(&mut pending) + line;
            if full.starts_with('[') && full.ends_with(']') {
                section = full[1..full.len() - 1].to_string();
                continue;
            }
            let (k, v) = full
                .split_once('=')
                .unwrap_or_else(|| panic!("{name}: not a key=value line: {full:?}"));
            entries.push((section.clone(), k.trim().to_string(), v.trim().to_string()));
        }
        Unit {
            name: name.to_string(),
            entries,
        }
    }

    /// All values of `key` in [Service] (an empty assignment resets, as in systemd).
    fn all(&self, key: &str) -> Vec<String> {
        let mut out = Vec::new();
        for (s, k, v) in &self.entries {
            if s == "Service" && k == key {
                if v.is_empty() {
                    out.clear();
                } else {
                    out.push(v.clone());
                }
            }
        }
        out
    }

    /// The effective (last) value of `key` in [Service].
    fn get(&self, key: &str) -> Option<String> {
        self.all(key).pop()
    }

    fn expect(&self, key: &str) -> String {
        self.get(key)
            .unwrap_or_else(|| panic!("{}: [Service] {key}= is missing", self.name))
    }

    fn expect_eq(&self, key: &str, want: &str) {
        let got = self.expect(key);
        assert_eq!(got, want, "{}: {key}={got}, want {key}={want}", self.name);
    }

    /// Space-separated list values of `key`, all lines merged.
    fn set(&self, key: &str) -> BTreeSet<String> {
        self.all(key)
            .iter()
            .flat_map(|v| v.split_whitespace().map(str::to_string).collect::<Vec<_>>())
            .collect()
    }
}

/// A systemd time span ("1s", "500ms", "1min 30s", bare number = seconds) in microseconds.
fn timespan_us(s: &str) -> u64 {
    let mut total = 0f64;
    let mut rest = s.trim();
    while !rest.is_empty() {
        let num_end = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(rest.len());
        let num: f64 = rest[..num_end]
            .parse()
            .unwrap_or_else(|_| panic!("bad time span {s:?}"));
        rest = rest[num_end..].trim_start();
        let unit_end = rest
            .find(|c: char| c.is_ascii_digit() || c == ' ')
            .unwrap_or(rest.len());
        let unit = &rest[..unit_end];
        rest = rest[unit_end..].trim_start();
        let mult = match unit {
            "us" | "usec" => 1.0,
            "ms" | "msec" => 1e3,
            "" | "s" | "sec" | "second" | "seconds" => 1e6,
            "m" | "min" | "minute" | "minutes" => 60e6,
            "h" | "hr" | "hour" | "hours" => 3600e6,
            _ => panic!("unknown time unit {unit:?} in {s:?}"),
        };
        total += num * mult;
    }
    total as u64
}

/// "0", "0 2", "0-1", "0,2-3" → CPU numbers.
fn cpu_list(s: &str) -> BTreeSet<usize> {
    let mut out = BTreeSet::new();
    for tok in s
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
    {
        if let Some((a, b)) = tok.split_once('-') {
            let (a, b): (usize, usize) = (a.parse().unwrap(), b.parse().unwrap());
            out.extend(a..=b);
        } else {
            out.insert(tok.parse().unwrap_or_else(|_| panic!("bad CPU list {s:?}")));
        }
    }
    out
}

/// `key = value` of `[section]` in a TOML file, by line (the root package has no toml dep).
fn toml_value(text: &str, section: &str, key: &str) -> Option<String> {
    let mut current = String::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.starts_with('[') && line.ends_with(']') {
            current = line[1..line.len() - 1].trim().to_string();
        } else if current == section {
            if let Some((k, v)) = line.split_once('=') {
                if k.trim() == key {
                    return Some(v.trim().to_string());
                }
            }
        }
    }
    None
}

// ---------------------------------------------------------------------------------------------
// Directives.

fn check_directives(unit: &Unit, config_arg: &str) {
    let n = &unit.name;
    unit.expect_eq("Type", "notify");
    unit.expect_eq("NotifyAccess", "main");
    unit.expect_eq(
        "ExecStart",
        &format!("{INSTALLED_BIN} run --config {config_arg}"),
    );
    let wd = timespan_us(&unit.expect("WatchdogSec"));
    assert!(
        wd > 0,
        "{n}: WatchdogSec must be > 0 (0 switches the watchdog off)"
    );
    unit.expect_eq("Restart", "on-failure");
    unit.expect_eq("KillSignal", "SIGTERM");
    let stop_us = timespan_us(&unit.expect("TimeoutStopSec"));

    let rtprio: i64 = unit
        .expect("LimitRTPRIO")
        .parse()
        .expect("LimitRTPRIO is a number");
    assert!(
        (1..=99).contains(&rtprio),
        "{n}: LimitRTPRIO={rtprio} not in 1..=99"
    );
    unit.expect_eq("LimitMEMLOCK", "infinity");
    let affinity = cpu_list(&unit.expect("CPUAffinity"));
    assert!(!affinity.is_empty(), "{n}: CPUAffinity is empty");

    unit.expect_eq("User", "motiongen");
    unit.expect_eq("Group", "motiongen");
    let caps: BTreeSet<String> = ["CAP_SYS_NICE", "CAP_IPC_LOCK"].map(String::from).into();
    assert_eq!(
        unit.set("CapabilityBoundingSet"),
        caps,
        "{n}: CapabilityBoundingSet must be exactly CAP_SYS_NICE CAP_IPC_LOCK"
    );
    assert_eq!(
        unit.set("AmbientCapabilities"),
        caps,
        "{n}: AmbientCapabilities must be exactly CAP_SYS_NICE CAP_IPC_LOCK"
    );
    unit.expect_eq("NoNewPrivileges", "yes");
    unit.expect_eq("UMask", "0007");
    unit.expect_eq("ProtectSystem", "full");
    unit.expect_eq("ProtectHome", "yes");

    // Settings that would break the shared memory or real time.
    let off = |key: &str| {
        if let Some(v) = unit.get(key) {
            assert!(
                matches!(v.as_str(), "no" | "false" | "0" | "off"),
                "{n}: {key}={v} breaks the daemon (see docs/systemd.md)"
            );
        }
    };
    off("PrivateTmp"); // clients must see the same /tmp/iceoryx2
    off("PrivateIPC");
    off("PrivateDevices"); // /dev/shm must stay the host's
    off("RestrictRealtime"); // forbids SCHED_FIFO
    off("RemoveIPC"); // deletes the user's /dev/shm segments on stop
    assert!(
        unit.get("CPUSchedulingPolicy").is_none(),
        "{n}: CPUSchedulingPolicy= would make every thread real-time; the daemon sets it per thread"
    );
    for key in ["ReadOnlyPaths", "InaccessiblePaths"] {
        for v in unit.set(key) {
            let v = v.trim_start_matches(['-', '+']);
            assert!(
                !["/tmp", "/dev/shm", "/dev", "/tmp/iceoryx2"].contains(&v),
                "{n}: {key}={v} hides the shared memory"
            );
        }
    }

    // Cross-check with the shipped default config, if the lead's file is there.
    let cfg_path = repo().join("config/motiongen.toml");
    match std::fs::read_to_string(&cfg_path) {
        Ok(cfg) => {
            for key in ["loop_priority", "publisher_priority"] {
                if let Some(p) = toml_value(&cfg, "rt", key) {
                    let p: i64 = p.parse().expect("priority is a number");
                    assert!(p <= rtprio, "{n}: LimitRTPRIO={rtprio} < rt.{key} = {p}");
                }
            }
            if let Some(cpus) = toml_value(&cfg, "rt", "loop_cpus") {
                let loop_cpus = cpu_list(cpus.trim_matches(['[', ']']));
                assert!(
                    affinity.is_disjoint(&loop_cpus),
                    "{n}: CPUAffinity={affinity:?} overlaps rt.loop_cpus = {loop_cpus:?}: the \
                     non-RT threads would share the loop's CPU (docs/systemd.md)"
                );
            }
            let period_us: u64 = toml_value(&cfg, "loop", "period_us")
                .map(|v| v.parse().unwrap())
                .unwrap_or(1000);
            if let Some(cycles) = toml_value(&cfg, "loop", "max_stop_cycles") {
                let bound = cycles.parse::<u64>().unwrap() * period_us;
                assert!(
                    stop_us > bound,
                    "{n}: TimeoutStopSec ({stop_us} us) must exceed the controlled-stop bound \
                     loop.max_stop_cycles x period ({bound} us)"
                );
            }
            assert!(
                wd >= 4 * period_us,
                "{n}: WatchdogSec ({wd} us) must be several loop periods ({period_us} us)"
            );
        }
        Err(e) => println!(
            "note: {}: {e}; config cross-checks skipped",
            cfg_path.display()
        ),
    }
}

#[test]
fn plain_unit_has_the_required_directives() {
    check_directives(
        &Unit::load("motiongen.service"),
        "/etc/motiongen/motiongen.toml",
    );
}

#[test]
fn template_unit_has_the_required_directives() {
    check_directives(&Unit::load("motiongen@.service"), "/etc/motiongen/%i.toml");
}

// ---------------------------------------------------------------------------------------------
// systemd-analyze verify.

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|e| e == "0"))
        })
        .unwrap_or(false)
}

fn find_in_path(prog: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/bin"), PathBuf::from("/bin")])
        .map(|d| d.join(prog))
        .find(|p| p.is_file())
}

fn tool(prog: &str) -> PathBuf {
    if let Some(p) = find_in_path(prog) {
        return p;
    }
    if !is_root() {
        panic!(
            "{prog} not found. It is in the Debian package `systemd`: \
             `sudo apt-get install -y systemd` (or scripts/setup.sh), then rerun."
        );
    }
    println!("{prog} not found; installing the Debian package `systemd` (running as root)");
    let install = || {
        Command::new("apt-get")
            .args(["install", "-y", "-qq", "--no-install-recommends", "systemd"])
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    if !install() {
        let _ = Command::new("apt-get").args(["update", "-qq"]).status();
        assert!(install(), "apt-get install -y systemd failed");
    }
    find_in_path(prog).unwrap_or_else(|| panic!("{prog} still missing after installing systemd"))
}

/// Output lines that come from the environment, not from our units: no running systemd / no
/// D-Bus (verify needs neither, but some versions mention them), the `motiongen` user not
/// existing on the build machine, and diagnostics about the host's own units that verify
/// loads as dependencies (multi-user.target, systemd-tmpfiles-setup.service, ...).
fn is_environmental(line: &str) -> bool {
    const PATTERNS: &[&str] = &[
        "System has not been booted with systemd",
        "Failed to connect to bus",
        "Failed to connect to system scope bus",
        "Failed to connect to user scope bus",
        "Failed to get D-Bus connection",
        "Running in chroot",
        "Failed to resolve user",
        "Failed to resolve group",
        "Failed to determine user credentials",
        "Failed to determine group credentials",
        "user motiongen",
        "group motiongen",
        "User=motiongen",
        "Group=motiongen",
        "\"motiongen\": No such process",
    ];
    let line = line.trim();
    line.is_empty()
        || PATTERNS.iter().any(|p| line.contains(p))
        // Not about our units at all (a host unit pulled in as a dependency).
        || !line.contains("motiongen")
}

struct Verified {
    output: String,
    status: std::process::ExitStatus,
    real: Vec<String>,
}

fn verify(analyze: &Path, file: &Path) -> Verified {
    let out = Command::new(analyze)
        .arg("verify")
        .arg(file)
        .output()
        .expect("run systemd-analyze");
    let output = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let real = output
        .lines()
        .filter(|l| !is_environmental(l))
        .map(str::to_string)
        .collect();
    Verified {
        output,
        status: out.status,
        real,
    }
}

/// Copy `systemd/<name>` to `dir/<as_name>` with the installed binary path replaced.
fn staged(dir: &Path, name: &str, as_name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let bin = env!("CARGO_BIN_EXE_motiongen");
    let text = std::fs::read_to_string(repo().join("systemd").join(name)).unwrap();
    let needle = format!("ExecStart={INSTALLED_BIN} ");
    assert_eq!(
        text.matches(&needle).count(),
        1,
        "{name}: expected exactly one `{needle}` line"
    );
    let text = edit(text.replace(&needle, &format!("ExecStart={bin} ")));
    let path = dir.join(as_name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn systemd_analyze_verify_accepts_both_units() {
    let analyze = tool("systemd-analyze");
    let dir = std::env::temp_dir().join(format!("mg-systemd-units-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    let mut failures = Vec::new();
    // The template is verified as itself (systemd instantiates it as `motiongen@i`) and as a
    // named instance.
    for (name, as_name) in [
        ("motiongen.service", "motiongen.service"),
        ("motiongen@.service", "motiongen@.service"),
        ("motiongen@.service", "motiongen@hexapod.service"),
    ] {
        let file = staged(&dir, name, as_name, |t| t);
        let v = verify(&analyze, &file);
        println!(
            "--- systemd-analyze verify {} (exit {}):\n{}--- end ({} real finding(s))",
            file.display(),
            v.status,
            v.output,
            v.real.len()
        );
        if !v.real.is_empty() {
            failures.push(format!("{as_name}:\n  {}", v.real.join("\n  ")));
        } else if !v.status.success() && v.output.contains("Failed to initialize manager") {
            failures.push(format!(
                "{as_name}: systemd-analyze could not start its offline manager in this \
                 environment, so nothing was verified:\n{}",
                v.output
            ));
        }
    }

    // Negative control: the same pipeline must report a real defect, so the filter above
    // cannot be hiding everything.
    let broken = staged(&dir, "motiongen.service", "motiongen.service", |t| {
        t.replace("UMask=0007", "UMaks=0007")
    });
    let v = verify(&analyze, &broken);
    println!(
        "--- negative control (UMask misspelt):\n{}--- end",
        v.output
    );
    assert!(
        v.real.iter().any(|l| l.contains("UMaks")),
        "systemd-analyze verify did not report a misspelt key as a real finding: {:?}",
        v.output
    );

    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        failures.is_empty(),
        "systemd-analyze verify:\n{}",
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// tmpfiles.d snippet: creates /tmp/iceoryx2 for the service user.

#[test]
fn tmpfiles_snippet_creates_the_iceoryx2_root_for_motiongen() {
    let conf = repo().join("systemd/motiongen.tmpfiles");
    let text = std::fs::read_to_string(&conf).unwrap();
    assert!(
        text.lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>()
                == ["d", "/tmp/iceoryx2", "0750", "motiongen", "motiongen", "-"]),
        "{}: missing `d /tmp/iceoryx2 0750 motiongen motiongen -`",
        conf.display()
    );
    if !is_root() {
        println!("note: not root; systemd-tmpfiles --root check skipped (it chowns)");
        return;
    }
    use std::os::unix::fs::MetadataExt;
    let tmpfiles = tool("systemd-tmpfiles");
    let root = std::env::temp_dir().join(format!("mg-tmpfiles-root-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("etc")).unwrap();
    std::fs::create_dir_all(root.join("tmp")).unwrap();
    std::fs::write(
        root.join("etc/passwd"),
        "motiongen:x:987:986::/nonexistent:/usr/sbin/nologin\n",
    )
    .unwrap();
    std::fs::write(root.join("etc/group"), "motiongen:x:986:\n").unwrap();
    let out = Command::new(&tmpfiles)
        .arg(format!("--root={}", root.display()))
        .arg("--create")
        .arg(&conf)
        .output()
        .expect("run systemd-tmpfiles");
    println!(
        "systemd-tmpfiles --create (exit {}): {}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "systemd-tmpfiles failed");
    let md = std::fs::metadata(root.join("tmp/iceoryx2")).expect("/tmp/iceoryx2 created");
    assert!(md.is_dir());
    assert_eq!((md.uid(), md.gid(), md.mode() & 0o7777), (987, 986, 0o750));
    let _ = std::fs::remove_dir_all(&root);
}
