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
