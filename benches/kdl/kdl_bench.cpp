// Orocos KDL side of the UR5 comparison (see benches/kdl/run.sh and benches/kdl_ours.rs).
//
// The same chain as motiongen's benchmark model: UR5, manufacturer's standard DH, followed by
// the angled tool (0.1 m along the flange z-axis, rotated 0.5 rad about the flange y-axis).
// The same seeded inputs (xorshift64*, same seed and draw order as benches/kdl_ours.rs) and the
// same timing method: batches of BATCH calls, time per call = batch time / BATCH.
//
// Measured per call:
//   fk           ChainFkSolverPos_recursive::JntToCart
//   jac          ChainJntToJacSolver::JntToJac
//   pinv         ChainIkSolverVel_pinv::CartToJnt (SVD pseudo-inverse; computes J itself)
//   fk_jac_pinv  the three above in sequence (what a velocity-level IK step calls)
//
// Usage: kdl_bench [--n N] [--rounds R]; prints one JSON object.

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolvervel_pinv.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace {

constexpr std::size_t kBatch = 64;
constexpr std::uint64_t kSeed = 0x00c0ffee12345678ULL;

// xorshift64* (Vigna), identical to benches/common/mod.rs.
struct Rng {
  std::uint64_t s;
  std::uint64_t next_u64() {
    s ^= s >> 12;
    s ^= s << 25;
    s ^= s >> 27;
    return s * 0x2545f4914f6cdd1dULL;
  }
  double next_f64() { return double(next_u64() >> 11) / double(1ULL << 53); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * next_f64(); }
};

KDL::Chain ur5_with_tool() {
  const double a[6] = {0.0, -0.425, -0.39225, 0.0, 0.0, 0.0};
  const double alpha[6] = {M_PI / 2, 0.0, 0.0, M_PI / 2, -M_PI / 2, 0.0};
  const double d[6] = {0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823};
  const KDL::Frame tool(KDL::Rotation::Rot2(KDL::Vector(0.0, 1.0, 0.0), 0.5),
                        KDL::Vector(0.0, 0.0, 0.1));
  KDL::Chain chain;
  for (int i = 0; i < 6; ++i) {
    // Frame::DH(a, alpha, d, theta) = RotZ(theta) TransZ(d) TransX(a) RotX(alpha).
    KDL::Frame tip = KDL::Frame::DH(a[i], alpha[i], d[i], 0.0);
    if (i == 5) tip = tip * tool;
    chain.addSegment(KDL::Segment(KDL::Joint(KDL::Joint::RotZ), tip));
  }
  return chain;
}

std::vector<double> batched(std::size_t n, std::size_t rounds,
                            const std::function<void(std::size_t)>& f) {
  std::vector<double> out;
  out.reserve(rounds * n / kBatch);
  for (std::size_t r = 0; r < rounds; ++r) {
    for (std::size_t b = 0; b < n / kBatch; ++b) {
      const auto t0 = std::chrono::steady_clock::now();
      for (std::size_t i = b * kBatch; i < (b + 1) * kBatch; ++i) f(i);
      const auto t1 = std::chrono::steady_clock::now();
      out.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / kBatch);
    }
  }
  return out;
}

std::string stats(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  auto rank = [&](double q) {
    std::size_t k = std::size_t(std::ceil(q * double(v.size())));
    k = std::min(std::max<std::size_t>(k, 1), v.size());
    return v[k - 1];
  };
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "{\"median_ns\":%.3f,\"p99_ns\":%.3f,\"max_ns\":%.3f,\"batches\":%zu}",
                rank(0.5), rank(0.99), rank(1.0), v.size());
  return buf;
}

std::size_t arg(int argc, char** argv, const char* name, std::size_t def) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], name) == 0) return std::strtoull(argv[i + 1], nullptr, 10);
  return def;
}

}  // namespace

int main(int argc, char** argv) {
  const std::size_t n = arg(argc, argv, "--n", 4096) / kBatch * kBatch;
  const std::size_t rounds = arg(argc, argv, "--rounds", 20);

  const KDL::Chain chain = ur5_with_tool();
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::ChainJntToJacSolver jac(chain);
  KDL::ChainIkSolverVel_pinv pinv(chain);  // defaults: eps 1e-5, 150 SVD iterations

  Rng rng{kSeed};
  std::vector<KDL::JntArray> qs(n, KDL::JntArray(6));
  std::vector<KDL::Twist> vs(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int j = 0; j < 6; ++j) qs[i](j) = rng.uniform(-M_PI, M_PI);
    double v[6];
    for (double& x : v) x = rng.uniform(-1.0, 1.0);
    vs[i] = KDL::Twist(KDL::Vector(v[0], v[1], v[2]), KDL::Vector(v[3], v[4], v[5]));
  }

  KDL::Frame f;
  KDL::Jacobian J(6);
  KDL::JntArray qd(6);

  // Checksums (outside the timing).
  double ck_fk = 0.0, ck_jac = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    fk.JntToCart(qs[i], f);
    ck_fk += f.p.x() + f.p.y() + f.p.z();
    jac.JntToJac(qs[i], J);
    ck_jac += J.data.sum();
  }

  volatile double sink = 0.0;
  auto t_fk = batched(n, rounds, [&](std::size_t i) {
    fk.JntToCart(qs[i], f);
    sink = sink + f.p.x();
  });
  auto t_jac = batched(n, rounds, [&](std::size_t i) {
    jac.JntToJac(qs[i], J);
    sink = sink + J(0, 0);
  });
  auto t_pinv = batched(n, rounds, [&](std::size_t i) {
    pinv.CartToJnt(qs[i], vs[i], qd);
    sink = sink + qd(0);
  });
  auto t_all = batched(n, rounds, [&](std::size_t i) {
    fk.JntToCart(qs[i], f);
    jac.JntToJac(qs[i], J);
    pinv.CartToJnt(qs[i], vs[i], qd);
    sink = sink + f.p.x() + J(0, 0) + qd(0);
  });

  std::printf(
      "{\"impl\":\"kdl\",\"n\":%zu,\"rounds\":%zu,\"batch\":%zu,\"fk\":%s,\"jac\":%s,"
      "\"pinv\":%s,\"fk_jac_pinv\":%s,\"checksum\":{\"fk\":%.17g,\"jac\":%.17g}}\n",
      n, rounds, kBatch, stats(t_fk).c_str(), stats(t_jac).c_str(), stats(t_pinv).c_str(),
      stats(t_all).c_str(), ck_fk, ck_jac);
  return 0;
}
