//! The ABI description is complete and true: fields tile every message without holes, the
//! type names match what iceoryx2 sees, and docs/ABI.md carries exactly the generated tables.
//!
//! `MOTIONGEN_BLESS=1 cargo test -p motiongen-ipc --test abi` rewrites the generated part of
//! docs/ABI.md after an intended layout change.

use iceoryx2::prelude::ZeroCopySend;
use motiongen_ipc::layout::{markdown, MESSAGES};
use motiongen_ipc::{DaemonStatus, JointCommand, TaskSetpoint};

const BEGIN: &str = "<!-- BEGIN GENERATED LAYOUT (crates/ipc/tests/abi.rs) -->\n";
const END: &str = "<!-- END GENERATED LAYOUT -->";

#[test]
fn fields_tile_each_message_without_holes() {
    for m in &MESSAGES {
        let mut next = 0;
        for f in m.fields {
            assert_eq!(
                f.offset, next,
                "{}.{}: hole or overlap before it",
                m.name, f.name
            );
            assert_eq!(
                f.offset % f.size.min(8),
                0,
                "{}.{} misaligned",
                m.name,
                f.name
            );
            next = f.offset + f.size;
        }
        assert_eq!(next, m.size, "{}: fields do not cover the struct", m.name);
        assert_eq!(m.align, 8, "{}", m.name);
    }
}

#[test]
fn type_names_match_the_derived_zero_copy_send() {
    // SAFETY: type_name is unsafe only because implementors must guarantee layout identity.
    let names = unsafe {
        [
            <TaskSetpoint as ZeroCopySend>::type_name(),
            <JointCommand as ZeroCopySend>::type_name(),
            <DaemonStatus as ZeroCopySend>::type_name(),
        ]
    };
    for (m, n) in MESSAGES.iter().zip(names) {
        assert_eq!(m.type_name, n);
    }
}

#[test]
fn abi_doc_contains_the_generated_tables() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ABI.md");
    let doc = std::fs::read_to_string(path).expect("docs/ABI.md exists");
    let generated = markdown();
    let (Some(b), Some(e)) = (doc.find(BEGIN), doc.find(END)) else {
        panic!("docs/ABI.md lacks the markers {BEGIN:?} / {END:?}");
    };
    let current = &doc[b + BEGIN.len()..e];
    if current != generated {
        if std::env::var_os("MOTIONGEN_BLESS").is_some() {
            let new = format!("{}{}{}{}", &doc[..b], BEGIN, generated, &doc[e..]);
            std::fs::write(path, new).expect("write docs/ABI.md");
            return;
        }
        println!("{generated}");
        panic!("docs/ABI.md is out of date; rerun with MOTIONGEN_BLESS=1 (table printed above)");
    }
}

/// The generated block `name` of docs/ABI.md (between `<!-- BEGIN GENERATED {name} ... -->` and
/// `<!-- END GENERATED {name} -->`) equals `generated`; `MOTIONGEN_BLESS=1` rewrites it.
fn check_block(name: &str, generated: &str) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ABI.md");
    let doc = std::fs::read_to_string(path).expect("docs/ABI.md exists");
    let begin = format!("<!-- BEGIN GENERATED {name} (crates/ipc/tests/abi.rs) -->\n");
    let end = format!("<!-- END GENERATED {name} -->");
    let (Some(b), Some(e)) = (doc.find(&begin), doc.find(&end)) else {
        panic!("docs/ABI.md lacks the markers {begin:?} / {end:?}");
    };
    if &doc[b + begin.len()..e] != generated {
        if std::env::var_os("MOTIONGEN_BLESS").is_some() {
            let new = format!("{}{}{}{}", &doc[..b], begin, generated, &doc[e..]);
            std::fs::write(path, new).expect("write docs/ABI.md");
            return;
        }
        println!("{generated}");
        panic!("docs/ABI.md block {name} is out of date; rerun with MOTIONGEN_BLESS=1");
    }
}

/// The joint-state writer's numbers (its `abi_version` among them) and the at-rest rule.
#[test]
fn abi_doc_contains_the_generated_joint_state_numbers() {
    check_block("JOINT STATE", &motiongen_ipc::drive::joint_state_markdown());
}

/// The drive side's timeouts and instance rules.
#[test]
fn abi_doc_contains_the_generated_drive_side_numbers() {
    check_block("DRIVE SIDE", &motiongen_ipc::drive::markdown());
}

const HEADER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/include/motiongen_abi.h");

#[test]
fn c_header_is_the_generated_one() {
    let generated = motiongen_ipc::cheader::render();
    let current = std::fs::read_to_string(HEADER).unwrap_or_default();
    if current != generated {
        if std::env::var_os("MOTIONGEN_BLESS").is_some() {
            std::fs::create_dir_all(concat!(env!("CARGO_MANIFEST_DIR"), "/include")).unwrap();
            std::fs::write(HEADER, &generated).expect("write the header");
            return;
        }
        panic!("{HEADER} is out of date; rerun with MOTIONGEN_BLESS=1");
    }
}

/// The header compiles as C11 and as C++17 with every warning an error, so each
/// `_Static_assert` on a size and an offset holds for the compiler, and a C program built with
/// it reads the values the Rust side wrote at the offsets the table gives.
#[test]
fn c_header_compiles_and_its_asserts_hold() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cheader");
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("check.c");
    std::fs::write(
        &src,
        format!(
            "#include \"{HEADER}\"\n#include <stdio.h>\n#include <string.h>\n\
             int main(void) {{\n  unsigned char buf[sizeof(motiongen_JointCommand)];\n\
             \x20 motiongen_JointCommand c;\n  if (fread(buf, 1, sizeof buf, stdin) != sizeof buf) return 2;\n\
             \x20 memcpy(&c, buf, sizeof c);\n\
             \x20 printf(\"%u %u %llu %llu %.17g %.17g %.17g %llu\\n\", c.abi_version, c.status,\n\
             \x20        (unsigned long long)c.sequence, (unsigned long long)c.cycle, c.q[35], c.x[5], c.h,\n\
             \x20        (unsigned long long)c.played_sequence);\n  return 0;\n}}\n"
        ),
    )
    .unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let exe = dir.join("check");
    let out = std::process::Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .unwrap_or_else(|e| panic!("running the C compiler '{cc}': {e}"));
    assert!(
        out.status.success(),
        "C11 compile failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    let cpp = dir.join("check.cpp");
    std::fs::write(
        &cpp,
        format!("#include \"{HEADER}\"\nint main() {{ return sizeof(motiongen_RobotInfo) == 2152 ? 0 : 1; }}\n"),
    )
    .unwrap();
    match std::process::Command::new(&cxx)
        .args(["-std=c++17", "-Wall", "-Werror", "-fsyntax-only"])
        .arg(&cpp)
        .output()
    {
        Ok(o) => assert!(
            o.status.success(),
            "C++17 compile failed:\n{}",
            String::from_utf8_lossy(&o.stderr)
        ),
        // A C++ compiler is optional on a build machine; the C compile above is not.
        Err(e) => println!("no C++ compiler '{cxx}' ({e}): C++ check skipped"),
    }
    // Values written by Rust, read by C through the header's struct.
    let mut c = JointCommand::EMPTY;
    c.status = 24;
    c.sequence = 123_456_789_012;
    c.cycle = 42;
    c.q[35] = -0.125;
    c.x[5] = 0.123_456_789_012_345_6;
    c.h = 61.5;
    c.played_sequence = 7;
    // SAFETY: JointCommand is repr(C) plain old data without padding.
    let bytes = unsafe {
        std::slice::from_raw_parts(
            (&c as *const JointCommand).cast::<u8>(),
            std::mem::size_of::<JointCommand>(),
        )
    };
    use std::io::Write;
    let mut child = std::process::Command::new(&exe)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(bytes).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        format!(
            "{} 24 123456789012 42 -0.125 {:.17} 61.5 7",
            motiongen_ipc::ABI_VERSION,
            0.123_456_789_012_345_6
        )
    );
}
