//! Shared by the bench targets: a seeded generator (identical to the one in
//! `benches/kdl/kdl_bench.cpp`, so both sides draw the same joint configurations), the paper's
//! Sec. 6.1 task pose and the repository paths.

#![allow(dead_code)]

use nalgebra::{Vector5, Vector6};

pub const DEG: f64 = std::f64::consts::PI / 180.0;

/// xorshift64* (Vigna): small, deterministic, the same in C++ (`benches/kdl/kdl_bench.cpp`).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [0, 1) with 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// Task pose of the paper's Sec. 6.1: r = (0.05, 0.03, 0.6) m, φx = 30°, φy = −30°.
pub fn y_sec61() -> Vector5<f64> {
    Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG)
}

pub fn pose(y: &Vector5<f64>, phi_z_rad: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z_rad)
}

/// A file of the repository (benches run with the package root as working directory, but do
/// not rely on it).
pub fn repo(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}
