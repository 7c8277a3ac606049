//! The motion crate's integration tests (one binary): the layer driven cycle by cycle as the
//! loop drives it, every command checked by an independent statement of the output invariant.

mod arm;
mod common;
mod job;
mod target;
mod track;
