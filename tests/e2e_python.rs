//! End-to-end tests of the Python client (`crates/client/python/`) against the real daemon:
//!
//! - a venv in the target dir with PyPI's `iceoryx2` at the version of the Rust crate in
//!   Cargo.lock (created once, reused while it matches) and the client package
//!   (`crates/client/python`, `pip install`ed fresh every run, used from the venv only); if
//!   python3, venv or pip fails, the tests fail with the reason — they never pass silently;
//! - `python_layout_matches_the_rust_abi`: the ctypes structures against `motiongen_ipc::layout`;
//! - `python_client_streams_the_milling_path`: the installed `motiongen-stream-milling`
//!   approaches the start (until status 24, target reached), streams the first 12 s of the
//!   milling path (samples from `TaskTrajectory::sample`, as CSV) to `motiongen run` and ends
//!   the stream with the end-of-stream flag; its own checks against the limits of the
//!   robot-info service and its summary, plus every command it received (dumped raw) through the Rust
//!   checker (manifold, limits, jumps, sequences), plus the daemon's final status;
//! - `python_client_runs_path_jobs`: the Python `JobClient` submits a segment of the paper's
//!   milling path (10 ms timing) to `motiongen run`, starts it, pauses it on the path,
//!   resumes it to the end, has bad jobs refused by name, runs the next segment from where the
//!   robot stands and aborts it; every command checked against the robot-info limits.
//! - `abi_mismatch_is_refused_by_both_clients`: Python creates motiongen services with the next
//!   ABI version (`ABI_VERSION + 1`); the Python and the Rust client both refuse them with an
//!   ABI mismatch.

mod common;

use common::*;
use motiongen_client::{Client, ConnectError, JointCommand};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The iceoryx2 version the Rust side is built with (Cargo.lock).
fn iceoryx2_version() -> String {
    let lock = std::fs::read_to_string(repo("Cargo.lock")).unwrap();
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l.trim() == "name = \"iceoryx2\"" {
            let v = lines.next().unwrap();
            return v
                .trim()
                .trim_start_matches("version = ")
                .trim_matches('"')
                .to_string();
        }
    }
    panic!("no iceoryx2 in Cargo.lock");
}

fn run(cmd: &mut Command, what: &str) -> std::process::Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}): {cmd:?}\n--- stdout:\n{}\n--- stderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The venv's python, with iceoryx2 installed (once per test binary; reused across runs).
fn python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        let t0 = Instant::now();
        let ver = iceoryx2_version();
        let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("py-venv-iceoryx2-{ver}"));
        let py = venv.join("bin/python");
        let check = format!(
            "import importlib.metadata as m, iceoryx2, setuptools, wheel; assert m.version('iceoryx2') == '{ver}', m.version('iceoryx2')"
        );
        let ok = py.exists()
            && Command::new(&py)
                .args(["-c", &check])
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
        if !ok {
            let _ = std::fs::remove_dir_all(&venv);
            let base = std::env::var("MOTIONGEN_PYTHON").unwrap_or_else(|_| "python3".into());
            run(
                Command::new(&base).args(["-m", "venv"]).arg(&venv),
                &format!("creating a venv with '{base} -m venv' (Debian: apt-get install python3-venv)"),
            );
            pip(
                &py,
                &[&format!("iceoryx2=={ver}"), "setuptools>=61", "wheel"],
                &format!("pip install iceoryx2=={ver} from PyPI (the Python client's dependency; CI needs PyPI access)"),
            );
            run(
                Command::new(&py).args(["-c", &check]),
                "importing the installed iceoryx2",
            );
        }
        // The client package, installed the way a user does (pip, from the repository), fresh
        // every run: the scripts below import it from the venv, never from the source tree.
        // pip builds in the directory it is given: install from a copy in the target dir so
        // the build leaves no `build/` or `*.egg-info` in the repository.
        let src = Path::new(env!("CARGO_TARGET_TMPDIR")).join("motiongen-client-src");
        let _ = std::fs::remove_dir_all(&src);
        std::fs::create_dir_all(&src).expect("copy dir");
        for f in [
            "pyproject.toml",
            "README.md",
            "motiongen_client.py",
            "motiongen_stream_milling.py",
        ] {
            std::fs::copy(repo("crates/client/python").join(f), src.join(f))
                .unwrap_or_else(|e| panic!("copying crates/client/python/{f}: {e}"));
        }
        pip(
            &py,
            &["--no-deps", "--no-build-isolation", "--force-reinstall", &src.to_string_lossy()],
            "pip install crates/client/python (the motiongen-client package)",
        );
        report(format!(
            "python: venv {} with iceoryx2=={ver} {}, motiongen-client installed, in {:.1} s",
            venv.display(),
            if ok { "reused" } else { "created" },
            t0.elapsed().as_secs_f64()
        ));
        py
    })
}

/// `python -m pip install --disable-pip-version-check --quiet ARGS`, asserted to succeed.
fn pip(py: &Path, args: &[&str], what: &str) {
    run(
        Command::new(py)
            .args([
                "-m",
                "pip",
                "install",
                "--disable-pip-version-check",
                "--quiet",
            ])
            .args(args),
        what,
    );
}

/// The tests of this binary one at a time: a Python process starting on the other core (import
/// of iceoryx2, ~0.3 s of CPU) made the 1 ms sender of the milling test late at its stream's
/// start in CI (the stream failed at sample 92).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A console script the package installed into the venv.
fn installed(name: &str) -> PathBuf {
    python().parent().unwrap().join(name)
}

#[test]
fn python_layout_matches_the_rust_abi() {
    let _serial = serial();
    let out = run(
        Command::new(python()).args(["-I", "-m", "motiongen_client", "layout"]),
        "python -I -m motiongen_client layout (the installed package)",
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let py = py.as_array().unwrap();
    // The client's messages; other ABI messages (robot side) are not the client's.
    let names: Vec<&str> = py.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "TaskSetpoint",
            "JointCommand",
            "DaemonStatus",
            "JobRequest",
            "JobReply"
        ]
    );
    let mut n_fields = 0;
    for p in py {
        let m = motiongen_ipc::layout::MESSAGES
            .iter()
            .chain(motiongen_ipc::layout::JOB_MESSAGES.iter())
            .find(|m| m.name == p["name"])
            .unwrap_or_else(|| panic!("no Rust message {}", p["name"]));
        assert_eq!(p["type_name"], m.type_name, "{}", m.name);
        assert_eq!(p["size"].as_u64(), Some(m.size as u64), "{}", m.name);
        assert_eq!(p["align"].as_u64(), Some(m.align as u64), "{}", m.name);
        let pf = p["fields"].as_array().unwrap();
        assert_eq!(pf.len(), m.fields.len(), "{} field count", m.name);
        for (f, q) in m.fields.iter().zip(pf) {
            assert_eq!(q[0], f.name, "{} field order", m.name);
            assert_eq!(
                q[1].as_u64(),
                Some(f.offset as u64),
                "{}.{}",
                m.name,
                f.name
            );
            assert_eq!(q[2].as_u64(), Some(f.size as u64), "{}.{}", m.name, f.name);
            n_fields += 1;
        }
    }
    report(format!(
        "python layout: 5 messages, {n_fields} fields: names, offsets, sizes, type names equal to motiongen_ipc::layout"
    ));
}

/// CSV of the trajectory samples (t, y, ẏ, ÿ in SI) from 0 to the first rest point of the
/// path at or after `t_min` (a waypoint: the stream ends at rest). Returns (samples, end time).
fn write_trajectory_csv(path: &Path, t_min: f64) -> (usize, f64) {
    let (_, traj, dt) = milling();
    let mut k_end = (t_min / dt).round() as usize;
    loop {
        let (sp, _) = traj.sample(k_end as f64 * dt);
        if k_end as f64 * dt >= traj.duration_s() || (sp.yd.amax() == 0.0 && sp.ydd.amax() == 0.0) {
            break;
        }
        k_end += 1;
    }
    let n = k_end + 1;
    let mut s = String::from("t_s,y0,y1,y2,y3,y4,yd0,yd1,yd2,yd3,yd4,ydd0,ydd1,ydd2,ydd3,ydd4\n");
    for k in 0..n {
        let t = k as f64 * dt;
        let (sp, _) = traj.sample(t);
        let v: Vec<String> = std::iter::once(t)
            .chain(sp.y.iter().copied())
            .chain(sp.yd.iter().copied())
            .chain(sp.ydd.iter().copied())
            .map(|x| format!("{x:?}"))
            .collect();
        s.push_str(&v.join(","));
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
    (n, k_end as f64 * dt)
}

#[test]
fn python_client_streams_the_milling_path() {
    let _serial = serial();
    // The first segments up to the rest point at or after 10 s (the full path is e2e_rust's).
    const T_MIN: f64 = 10.0;
    let t_test = Instant::now();
    let py = python();
    let dir = TestDir::new("python");
    let csv = dir.path().join("milling.csv");
    let (n, t_end) = write_trajectory_csv(&csv, T_MIN);
    let dump = dir.path().join("commands.bin");
    let prefix = unique_prefix("python");
    // A 30 ms stream delay (jitter buffer), as e2e_rust's full path: without one a client
    // stall on a loaded VM ends the stream (CI, session 11: 84 late sends, a jump at 5.5 s,
    // the rest refused; docs/faults.md).
    let cfg = write_config(dir.path(), &prefix, &[("motion", "stream_delay_ms", "30")]);
    let mut d = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon");
    let mut watcher = d.connect(Duration::from_secs(20));
    drop(watcher);

    let t_py = Instant::now();
    let _ = py;
    let mut child = Command::new(installed("motiongen-stream-milling"))
        .arg("--csv")
        .arg(&csv)
        .args(["--prefix", &prefix])
        .arg("--dump")
        .arg(&dump)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut summary = None;
    let mut lines = Vec::new();
    for line in BufReader::new(child.stdout.take().unwrap()).lines() {
        let line = line.unwrap();
        if let Some(j) = line.strip_prefix("SUMMARY ") {
            summary = Some(serde_json::from_str::<serde_json::Value>(j).unwrap());
        } else {
            report(format!("python> {line}"));
            lines.push(line);
        }
    }
    let out = child.wait_with_output().unwrap();
    let py_s = t_py.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "stream_milling.py failed ({}):\n{}\n--- stderr:\n{stderr}",
        out.status,
        lines.join("\n")
    );
    let s = summary.expect("the script printed no SUMMARY line");
    report(format!(
        "python: streamed {n} samples ({t_end:.3} s of the path, ending at rest) in {py_s:.1} s: {}",
        serde_json::json!({
            "commands_received": s["commands_received"], "late_sends": s["late_sends"],
            "approach_s": s["approach_s"], "track_wall_s": s["track_wall_s"],
            "final_phi_z_deg": s["final_phi_z_deg"], "final_cond": s["final_cond"],
            "max_cond": s["max_cond"], "by_status": s["by_status"], "by_state": s["by_state"],
            "sequence_gaps": s["sequence_gaps"],
        })
    ));
    // Its own checks.
    assert_eq!(s["track_setpoints"].as_u64(), Some(n as u64));
    assert_eq!(s["answered_track"], true);
    assert_eq!(s["limits_checked"], true);
    for k in [
        "bad_header",
        "non_finite",
        "limit_violations",
        "sequence_errors",
        "answer_order_errors",
        "foreign_abi_commands",
    ] {
        assert_eq!(
            s[k].as_u64(),
            Some(0),
            "script's {k}: {:?}",
            s["first_problems"]
        );
    }
    // φz printed every 0.5 s and at the end.
    let printed = lines.iter().filter(|l| l.contains("phi_z")).count();
    assert!(
        printed as f64 >= t_end / 0.5,
        "{printed} phi_z lines printed"
    );
    // Plausible final φz / cond (set2, phi_z0 45 deg; the offline simulation of the whole path
    // stays below cond 550).
    let phi = s["final_phi_z_deg"].as_f64().unwrap();
    let cond = s["final_cond"].as_f64().unwrap();
    assert!(phi.is_finite() && phi.abs() < 360.0, "final phi_z {phi}");
    assert!(
        cond.is_finite() && (1.0..1000.0).contains(&cond),
        "final cond {cond}"
    );
    // ... and close to the offline simulation of the same setting at the same path time
    // (compared below at the command answering the last track setpoint; after it the stream
    // ends and the daemon holds there).
    let sim_csv = dir.path().join("sim.csv");
    run(
        Command::new(BIN)
            .args(["simulate", "--scenario"])
            .arg(repo(MILLING))
            .args(["--setting", "set2", "--out"])
            .arg(&sim_csv),
        "motiongen simulate",
    );
    let sim = std::fs::read_to_string(&sim_csv).unwrap();
    let key = format!("{t_end:.3},");
    let row: Vec<f64> = sim
        .lines()
        .find(|l| l.starts_with(&key))
        .unwrap_or_else(|| panic!("no sample at t = {t_end:.3} s in the simulation"))
        .split(',')
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect();
    let sim_at_end = (row[2], row[3]);

    // Every command the script received, through the Rust checker (its raw bytes: this also
    // proves the Python structure reads the wire format the Rust side writes).
    let bytes = std::fs::read(&dump).unwrap();
    let size = std::mem::size_of::<JointCommand>();
    assert_eq!(bytes.len() % size, 0);
    let (model, _, dt) = milling();
    let mut chk = Checker::new(&model, dt);
    for chunk in bytes.chunks_exact(size) {
        // SAFETY: JointCommand is repr(C), Copy, plain old data (u32/u64/f64 only), any bit
        // pattern is a valid value; read_unaligned copes with the Vec's alignment.
        let c: JointCommand = unsafe { std::ptr::read_unaligned(chunk.as_ptr().cast()) };
        chk.check(&c);
    }
    report(format!(
        "python: Rust checker over the dump: {}",
        chk.stats.summary()
    ));
    chk.stats
        .assert_clean("commands received by the Python client");
    assert_eq!(chk.stats.commands, s["commands_received"].as_u64().unwrap());
    // The client read (nearly) every command the daemon produced while it was connected: the
    // span of command sequences it saw, not the number of samples (on a loaded VM the daemon
    // skips periods — seen: 2 400 of 14 122 in CI — and the stream ring plays them later).
    let commands: Vec<JointCommand> = bytes
        .chunks_exact(size)
        .map(|b| unsafe { std::ptr::read_unaligned::<JointCommand>(b.as_ptr().cast()) })
        .collect();
    let (first_c, last_c) = (commands[0], commands[commands.len() - 1]);
    let produced = last_c.sequence - first_c.sequence + 1;
    let periods = last_c.cycle - first_c.cycle + 1;
    report(format!(
        "python: received {} of the {produced} commands produced in its {periods} periods ({} skipped by the daemon)",
        commands.len(),
        periods - produced
    ));
    assert!(
        commands.len() as f64 >= 0.95 * produced as f64,
        "the client read {} of {produced} commands",
        commands.len()
    );
    assert!(periods >= n as u64, "{periods} periods for {n} samples");
    let last = chk.last.unwrap();
    assert!((last.x[5] / DEG - phi).abs() < 1e-9);
    let sent = s["setpoints_sent"].as_u64().unwrap();
    // The command that played the last track sample (or, if the client missed that one in a
    // catch-up burst, the latest sample played before it: the path ends at rest there).
    let at_end = commands
        .iter()
        .copied()
        .filter(|c| c.played_sequence <= sent)
        .max_by_key(|c| c.played_sequence)
        .expect("track samples were played");
    assert!(
        at_end.played_sequence + 5 >= sent,
        "played up to {} of {sent}",
        at_end.played_sequence
    );
    let (sim_phi, sim_cond) = sim_at_end;
    report(format!(
        "python: at the last track setpoint (t = {t_end:.3} s) phi_z {:.2} deg, cond {:.2}; offline simulation there: {sim_phi:.2} deg, {sim_cond:.2}; after the end of the stream: {phi:.2} deg, {cond:.2}",
        at_end.x[5] / DEG,
        at_end.h
    ));
    assert!(
        (at_end.x[5] / DEG - sim_phi).abs() < 1.0,
        "phi_z {:.2} deg vs offline {sim_phi:.2} deg",
        at_end.x[5] / DEG
    );

    // The typed helpers of the installed package on the same daemon (idle, holding at the end
    // of the milling stream): a second stream by `Client.stream`, then `hold`.
    let out = run(
        Command::new(py).args(["-I", "-c", HELPERS, &prefix]),
        "python -I -c HELPERS (typed helpers of the installed package)",
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let j: serde_json::Value = text
        .lines()
        .find_map(|l| l.strip_prefix("HELPERS "))
        .map(|l| serde_json::from_str(l).unwrap())
        .unwrap_or_else(|| panic!("no HELPERS line in {text}"));
    report(format!("python: typed helpers: {j}"));
    assert_eq!(j["problems"].as_u64(), Some(0), "{j}");
    assert!(j["commands"].as_u64().unwrap() >= 300, "{j}");
    // At the end sample (2 mm) to 0.1 µm: a Python sender late by a period on a loaded VM can
    // get a sample approached partially (status 33), which may leave the pose nanometres short.
    assert!(
        (j["moved_x_mm"].as_f64().unwrap() - 2.0).abs() < 1e-4,
        "{j}"
    );
    assert_eq!(j["held"], true, "{j}");
    assert_eq!(j["rejected"].as_u64(), Some(0), "{j}");

    watcher = d.connect(Duration::from_secs(5));
    let (st, exit, stdout) = terminate(&mut d, &mut watcher, None);
    report(format!("python: daemon final status: {}", status_line(&st)));
    assert!(exit.success(), "{exit}: {stdout}");
    check_counters(&st);
    // Both streams (the script's and the helpers') ended by their flag, not by a timeout.
    assert_eq!(
        (st.stream_ends, st.stale_events),
        (2, 0),
        "stream ends / stale events"
    );
    assert_eq!(
        st.rejected_abi + st.rejected_mode + st.rejected_non_finite + st.rejected_sequence,
        0
    );
    // Accepted: both streams' setpoints (the script's and the helpers'), less those superseded
    // in a period by a newer one. (How many are superseded depends on the load: in a CI run
    // beside two busy cores, 692 skipped periods, 8 843 of 14 437 were superseded — every one
    // still accounted for; a share of accepted ones is not an invariant.)
    let sent_all = sent + j["sent"].as_u64().unwrap_or(0);
    assert!(
        st.setpoints_accepted > 0 && st.setpoints_accepted + st.setpoints_superseded <= sent_all,
        "accepted {} + superseded {} of {sent_all} sent ({sent} by the script)",
        st.setpoints_accepted,
        st.setpoints_superseded
    );
    report(format!(
        "python: test took {:.1} s",
        t_test.elapsed().as_secs_f64()
    ));
}

/// The typed helpers (`robot_info`, `stream`, `hold`) against a daemon at rest: a 0.3 s
/// minimum-jerk move of +2 mm in x from the current pose, played to its end sample, then a
/// hold; every command through
/// the package's `CommandChecker` with the daemon's own limits. Prints one `HELPERS {json}` line.
const HELPERS: &str = r#"
import json, sys, time
import motiongen_client as mg
c = mg.Client.connect(sys.argv[1], wait_s=5.0)
chk = mg.CommandChecker(c.robot_info().limits())
last, t0 = None, time.monotonic()
while last is None and time.monotonic() - t0 < 2.0:
    last = c.latest_command()
    time.sleep(0.002)
y0 = list(last.x[:5])
T, n, dx = 0.3, 300, 2e-3
def sample(k):
    u = k / n
    s, sd, sdd = 10*u**3 - 15*u**4 + 6*u**5, (30*u**2 - 60*u**3 + 30*u**4) / T, (60*u - 180*u**2 + 120*u**3) / T**2
    return ([y0[0] + dx*s] + y0[1:], [dx*sd, 0, 0, 0, 0], [dx*sdd, 0, 0, 0, 0])
seen = []
def absorb(cmds):
    for m in cmds:
        chk.check(m)
        seen.append(m)
seq = c.stream([sample(k) for k in range(n + 1)], 1, on_commands=absorb)
# The daemon may play a few samples behind the sender (and extrapolate past a late one): a hold
# now would stop short of the end. The end flag makes it hold by itself at the end sample.
t0 = time.monotonic()
played_end = False
while time.monotonic() - t0 < 2.0:
    time.sleep(0.001)
    absorb(c.receive_commands())
    played_end = played_end or any(m.played_sequence >= seq - 1 for m in seen[-50:])
    if played_end and seen and seen[-1].status == mg.STATUS_HOLDING:
        break
held, holds = False, 0
for k in range(300):
    c.hold(seq + k)
    holds += 1
    time.sleep(0.001)
    absorb(c.receive_commands())
    if seen and seen[-1].status in (mg.STATUS_HOLDING, mg.STATUS_TARGET_REACHED):
        held = True
        break
end = seen[-1]
rejected = sum(1 for m in seen if m.status in (mg.STATUS_REJECT_STREAM_START, mg.STATUS_REJECT_JUMP))
print("HELPERS " + json.dumps({"problems": chk.problems(), "commands": len(seen), "held": held,
      "sent": n + 1 + holds,
      "moved_x_mm": (end.x[0] - y0[0]) * 1e3, "rejected": rejected,
      "last_status": end.status}), flush=True)
c.close()
"#;

/// Python side of the refusal test: create the three services under PREFIX with ABI version
/// `ABI_VERSION + 1`, check that the Python client refuses them, tell the Rust side, wait for stdin to close.
const FAKE_DAEMON: &str = r#"
import sys
# motiongen_client: the installed package (argv[1] is the source tree, unused)
import motiongen_client as mg, iceoryx2 as iox2
iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
prefix = sys.argv[2]
node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
attrs = iox2.AttributeSpecifier.new().define(
    iox2.AttributeKey.new(mg.ABI_ATTRIBUTE_KEY), iox2.AttributeValue.new(str(mg.ABI_VERSION + 1)))
keep = []
for kind, t in (("setpoint", mg.TaskSetpoint), ("command", mg.JointCommand), ("status", mg.DaemonStatus)):
    s = node.service_builder(iox2.ServiceName.new(f"{prefix}/{kind}")).publish_subscribe(t).create_with_attributes(attrs)
    keep.append(s)
keep.append(keep[1].publisher_builder().create())
try:
    mg.Client.connect(prefix)
    print("PY-CONNECTED", flush=True)
except mg.AbiMismatch as e:
    print("PY-REFUSED", e, flush=True)
sys.stdin.read()
"#;

/// The Python side of `python_client_runs_path_jobs`: argv = client dir, prefix, JSON of the
/// two jobs; prints one JSON line of what it saw.
const PY_JOBS: &str = r#"
import json, math, sys, time
sys.path.insert(0, sys.argv[1])
import motiongen_client as mg

prefix, jobs = sys.argv[2], json.loads(sys.argv[3])
c = mg.Client.connect(prefix, wait_s=20.0)
info = c.robot_info()
chk = mg.CommandChecker(info.limits())
j = mg.JobClient(c)
out = {"refusals": {}, "states": []}

def pump():
    for cmd in c.receive_commands():
        chk.check(cmd)
        out["last_x"] = list(cmd.x)
        out["last_qd_max"] = max(abs(v) for v in cmd.qd)

def until(state, limit_s):
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        pump()
        s = c.latest_status()
        if s is not None and s.job_state == mg.JOB_STATES[state]:
            out["states"].append(state)
            return s
        time.sleep(0.005)
    s = c.latest_status()
    raise SystemExit(f"job state {state} not reached: {mg.JOB_STATE_NAMES.get(s.job_state) if s else None}")

a, b = jobs
def submit(job_id, spec, **kw):
    return j.submit(job_id, spec["waypoints"], spec["v_max_m_s"], spec["v_max_rad_s"],
                    spec["t_acc_s"], spec["t_jerk_s"], phi_z_hints=spec["hints"], **kw)

r = j.submit(9, a["waypoints"][:1], a["v_max_m_s"], a["v_max_rad_s"], a["t_acc_s"], a["t_jerk_s"])
out["refusals"]["one_waypoint"] = mg.JOB_RESULTS[r.result]
bad = [list(w) for w in a["waypoints"]]
bad[1][0] = float("nan")
r = j.submit(9, bad, a["v_max_m_s"], a["v_max_rad_s"], a["t_acc_s"], a["t_jerk_s"])
out["refusals"]["nan"] = mg.JOB_RESULTS[r.result]
out["refusals"]["start_unknown"] = mg.JOB_RESULTS[j.start(99).result]
out["refusals"]["feed_2"] = mg.JOB_RESULTS[j.feed(99, 2.0).result]

r = submit(1, a)
out["accepted"] = r.as_dict()
assert r.result == 0, r.as_dict()
assert j.start(1).result == 0
until("running", 60)
time.sleep(1.5)
assert j.pause(1).result == 0
s = until("paused", 10)
# The task is at rest once paused; phi_z settles on phi_z*(tau) with the reference law
# (critically damped, 20 rad/s): wait for the joints to come to rest (at most 3 s).
t_paused = time.monotonic()
time.sleep(0.3)
pump()
while out["last_qd_max"] >= 1e-9 and time.monotonic() - t_paused < 3.0:
    time.sleep(0.05)
    pump()
out["paused_settle_s"] = time.monotonic() - t_paused
out["paused_s"] = s.job_s
out["paused_remaining_inf"] = math.isinf(s.job_remaining_s)
out["paused_qd_max"] = out["last_qd_max"]
out["paused_x"] = out["last_x"]
out["refusals"]["pause_twice_then_resume_twice"] = [mg.JOB_RESULTS[j.pause(1).result],
                                                    mg.JOB_RESULTS[j.resume(1).result],
                                                    mg.JOB_RESULTS[j.resume(1).result]]
until("done", 60)
time.sleep(0.05)
pump()
out["done_x"] = out["last_x"]

r = submit(2, b)
assert r.result == 0, r.as_dict()
assert j.start(2).result == 0
until("running", 60)
time.sleep(1.0)
assert j.abort(2).result == 0
until("aborted", 5)
t0 = time.monotonic()
while time.monotonic() - t0 < 10:
    pump()
    if out["last_qd_max"] == 0.0:
        break
    time.sleep(0.01)
out["abort_rest"] = out["last_qd_max"] == 0.0
out["commands"] = chk.commands
out["problems"] = chk.problems()
out["first_problems"] = chk.first_problems
out["states_seen"] = sorted(chk.by_state)
j.close()
c.close()
print(json.dumps(out))
"#;

#[test]
fn python_client_runs_path_jobs() {
    let _serial = serial();
    let py = python();
    let dir = TestDir::new("py-jobs");
    let prefix = unique_prefix("pyjobs");
    let cfg = write_config(
        dir.path(),
        &prefix,
        &[("telemetry", "status_rate_hz", "50.0")],
    );
    let mut d = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon");
    let _c = d.connect(Duration::from_secs(20));
    let text = std::fs::read_to_string(repo("config/scenarios/milling_bezel.toml")).unwrap();
    let sc = motiongen_control::scenario::parse_scenario(&text, "milling_bezel.toml").unwrap();
    let path = motiongen_planning::PathSpec::from_scenario(&sc).unwrap();
    let part = |k: usize| {
        serde_json::json!({
            "waypoints": [path.waypoints[k].as_slice(), path.waypoints[k + 1].as_slice()],
            "hints": [path.phi_z_hints_rad[k], path.phi_z_hints_rad[k + 1]],
            "v_max_m_s": path.v_max_m_s, "v_max_rad_s": path.v_max_rad_s,
            "t_acc_s": path.t_acc_s, "t_jerk_s": path.t_jerk_s,
        })
    };
    let jobs = serde_json::json!([part(0), part(1)]).to_string();
    let out = Command::new(py)
        .args(["-c", PY_JOBS])
        .arg(repo("crates/client/python"))
        .arg(&prefix)
        .arg(&jobs)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python jobs client failed ({}):\n{stdout}\n{}\n--- daemon:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        d.stderr_text()
    );
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    report(format!("python jobs: {v}"));
    let r = &v["refusals"];
    assert_eq!(r["one_waypoint"], "JOB_WAYPOINT_COUNT");
    assert_eq!(r["nan"], "JOB_NON_FINITE");
    assert_eq!(r["start_unknown"], "JOB_UNKNOWN_JOB");
    assert_eq!(r["feed_2"], "JOB_BAD_FEED");
    assert_eq!(
        r["pause_twice_then_resume_twice"],
        serde_json::json!(["JOB_OK", "JOB_OK", "JOB_WRONG_STATE"])
    );
    assert_eq!(
        v["accepted"]["max_cond_per_segment"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    let s = v["paused_s"].as_f64().unwrap();
    assert!(s > 0.0 && s < 1.0, "paused at s = {s}");
    // The task at rest; φz settles on the reference at φz*(τ) (the reference law, 20 rad/s:
    // 2.4e-8 rad/s left 0.3 s after the pause in one CI run, where the plan turns φz on
    // segment 0), then rates ~1e-14 rad/s.
    assert!(
        v["paused_qd_max"].as_f64().unwrap() < 1e-9,
        "at rest while paused (waited {} s)",
        v["paused_settle_s"]
    );
    assert_eq!(
        v["paused_remaining_inf"], true,
        "remaining time while paused"
    );
    // Paused on the path: y, z, φx, φy of segment 0 are constant, x between its ends.
    let px: Vec<f64> = serde_json::from_value(v["paused_x"].clone()).unwrap();
    let (w0, w1) = (path.waypoints[0], path.waypoints[1]);
    for i in 1..5 {
        assert!(
            (px[i] - w0[i]).abs() < 1e-9,
            "paused off the path in axis {i}: {px:?}"
        );
    }
    assert!(px[0] > w0[0] && px[0] < w1[0]);
    let dx: Vec<f64> = serde_json::from_value(v["done_x"].clone()).unwrap();
    assert!(
        (0..5).all(|i| (dx[i] - w1[i]).abs() < 1e-9),
        "done at {dx:?}"
    );
    assert_eq!(v["abort_rest"], true);
    assert_eq!(v["problems"], 0, "{}", v["first_problems"]);
    assert!(v["states_seen"]
        .as_array()
        .unwrap()
        .contains(&serde_json::json!(7)));
    d.signal(libc::SIGTERM);
    assert!(d.wait_exit(Duration::from_secs(20)).success());
}

#[test]
fn abi_mismatch_is_refused_by_both_clients() {
    let _serial = serial();
    let py = python();
    let prefix = unique_prefix("abi2");
    let mut child = Command::new(py)
        .args(["-c", FAKE_DAEMON])
        .arg(repo("crates/client/python"))
        .arg(&prefix)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut first)
        .unwrap();
    let rust = Client::connect(&prefix).map(|_| ());
    drop(child.stdin.take()); // EOF: the fake daemon exits
    let out = child.wait_with_output().unwrap();
    report(format!(
        "abi refusal: Python client: {}; Rust client: {:?}",
        first.trim(),
        rust.as_ref().map_err(|e| e.to_string())
    ));
    let other = motiongen_ipc::ABI_VERSION + 1;
    assert!(
        first.starts_with("PY-REFUSED") && first.contains(&format!("ABI version {other}")),
        "Python client: {first:?}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    match rust {
        Err(ConnectError::AbiMismatch {
            daemon: Some(v), ..
        }) if v == other => {}
        other => panic!("Rust client: {other:?}"),
    }
}

/// The Python client's `JobWatch` (docs/ABI.md "Restarts") gives the Rust client's verdicts on
/// the same status records, and its job result names are the Rust table's.
#[test]
fn python_job_watch_matches_the_rust_rule() {
    use motiongen_client::{DaemonStatus, JobProgress, JobState, JobWatch};
    let _serial = serial();
    // (sequence, cycles, job_id, job_state) records, fed in order to a watch of job 7.
    let recs: [(u64, u64, u64, JobState); 6] = [
        (5, 500, 2, JobState::Done),
        (10, 1000, 7, JobState::Running),
        (11, 1100, 7, JobState::Running),
        (1, 5, 0, JobState::None),
        (50, 9000, 7, JobState::Running),
        (51, 9100, 7, JobState::Done),
    ];
    let mut w = JobWatch::new(7);
    let rust: Vec<String> = recs
        .iter()
        .map(|&(sequence, cycles, job_id, st)| {
            let s = DaemonStatus {
                sequence,
                cycles,
                job_id,
                job_state: st as u32,
                ..Default::default()
            };
            match w.update(&s) {
                JobProgress::Active(_) => "active".to_string(),
                JobProgress::Ended { state, .. } => format!("ended {}", state as u32),
                JobProgress::DaemonRestarted => "restarted".to_string(),
                JobProgress::Other => "other".to_string(),
            }
        })
        .collect();
    let script = format!(
        r#"
import json, motiongen_client as mg
w = mg.JobWatch(7)
out = []
for (seq, cyc, job, st) in {recs}:
    s = mg.DaemonStatus()
    s.sequence, s.cycles, s.job_id, s.job_state = seq, cyc, job, st
    state, result = w.update(s)
    if w.restarted:
        assert (state, result) == ("failed", mg.JOB_CODE["JOB_DAEMON_RESTARTED"])
        out.append("restarted")
    elif state == "other":
        out.append("other")
    elif state in ("done", "aborted", "failed"):
        out.append("ended %d" % mg.JOB_STATES[state])
    else:
        out.append("active")
print(json.dumps({{"verdicts": out, "results": mg.JOB_RESULTS}}))
"#,
        recs = serde_json::to_string(
            &recs
                .iter()
                .map(|r| (r.0, r.1, r.2, r.3 as u32))
                .collect::<Vec<_>>()
        )
        .unwrap()
    );
    let out = run(
        Command::new(python()).args(["-I", "-c", &script]),
        "python JobWatch",
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let py: Vec<String> = v["verdicts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap().to_string())
        .collect();
    assert_eq!(py, rust);
    assert_eq!(
        rust,
        [
            "other",
            "active",
            "active",
            "restarted",
            "restarted",
            "restarted"
        ]
    );
    for c in motiongen_ipc::codes::JOB_CODES {
        assert_eq!(
            v["results"][c.code.to_string()].as_str(),
            Some(c.name),
            "Python JOB_RESULTS[{}]",
            c.code
        );
    }
    report(format!(
        "python JobWatch: {py:?} as the Rust client; {} job result names as the Rust table",
        motiongen_ipc::codes::JOB_CODES.len()
    ));
}
