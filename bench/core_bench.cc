// core_bench: the dual-quaternion core beside Eigen doing the same work, in one binary.
// Each benchmark processes a batch of kBatch independent inputs per iteration (throughput),
// except the N-point benchmarks, which apply one transform to 1e6 points.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"

namespace frametree {
namespace {

constexpr int kBatch = 1024;
constexpr int kPoints = 1000000;
constexpr unsigned kSeed = 20240607;  // fixed: every run sees the same inputs

struct RawPose {
  double w, x, y, z, tx, ty, tz;
};

std::vector<RawPose> RandomPoses(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<RawPose> out;
  out.reserve(n);
  for (int i = 0; i < n; ++i) {
    double w = g(rng), x = g(rng), y = g(rng), z = g(rng);
    const double s = 1.0 / std::sqrt(w * w + x * x + y * y + z * z);
    out.push_back({w * s, x * s, y * s, z * s, 10 * g(rng), 10 * g(rng), 10 * g(rng)});
  }
  return out;
}

std::vector<RigidTransform> Ours(const std::vector<RawPose>& raw) {
  std::vector<RigidTransform> out;
  out.reserve(raw.size());
  for (const RawPose& p : raw) {
    out.push_back(RigidTransform::FromRotationTranslation(Quaternion(p.w, p.x, p.y, p.z),
                                                          Vector3(p.tx, p.ty, p.tz)));
  }
  return out;
}

struct EigenQt {
  Eigen::Quaterniond q;
  Eigen::Vector3d t;
};

std::vector<EigenQt> AsEigenQt(const std::vector<RawPose>& raw) {
  std::vector<EigenQt> out;
  out.reserve(raw.size());
  for (const RawPose& p : raw) {
    out.push_back({Eigen::Quaterniond(p.w, p.x, p.y, p.z), Eigen::Vector3d(p.tx, p.ty, p.tz)});
  }
  return out;
}

std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> AsIsometry(
    const std::vector<RawPose>& raw) {
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> out;
  out.reserve(raw.size());
  for (const RawPose& p : raw) {
    Eigen::Isometry3d iso = Eigen::Isometry3d::Identity();
    iso.linear() = Eigen::Quaterniond(p.w, p.x, p.y, p.z).toRotationMatrix();
    iso.translation() = Eigen::Vector3d(p.tx, p.ty, p.tz);
    out.push_back(iso);
  }
  return out;
}

std::vector<Vector3> RandomPoints(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-100.0, 100.0);
  std::vector<Vector3> out(n);
  for (Vector3& p : out) p = Vector3(u(rng), u(rng), u(rng));
  return out;
}

// ---- compose ----
void BM_Compose_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  const auto b = Ours(RandomPoses(kBatch, kSeed + 1));
  std::vector<RigidTransform> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = a[i] * b[i];
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Compose_DualQuaternion);

void BM_Compose_EigenQuaternionVector(benchmark::State& state) {
  const auto a = AsEigenQt(RandomPoses(kBatch, kSeed));
  const auto b = AsEigenQt(RandomPoses(kBatch, kSeed + 1));
  std::vector<EigenQt> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) {
      c[i].q = a[i].q * b[i].q;
      c[i].t = a[i].q * b[i].t + a[i].t;
    }
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Compose_EigenQuaternionVector);

void BM_Compose_EigenIsometry(benchmark::State& state) {
  const auto a = AsIsometry(RandomPoses(kBatch, kSeed));
  const auto b = AsIsometry(RandomPoses(kBatch, kSeed + 1));
  auto c = a;
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = a[i] * b[i];
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Compose_EigenIsometry);

// ---- inverse ----
void BM_Inverse_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  std::vector<RigidTransform> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = a[i].Inverse();
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Inverse_DualQuaternion);

void BM_Inverse_EigenQuaternionVector(benchmark::State& state) {
  const auto a = AsEigenQt(RandomPoses(kBatch, kSeed));
  std::vector<EigenQt> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) {
      c[i].q = a[i].q.conjugate();
      c[i].t = -(c[i].q * a[i].t);
    }
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Inverse_EigenQuaternionVector);

void BM_Inverse_EigenIsometry(benchmark::State& state) {
  const auto a = AsIsometry(RandomPoses(kBatch, kSeed));
  auto c = a;
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = a[i].inverse(Eigen::Isometry);
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Inverse_EigenIsometry);

// ---- apply to one point (a different transform and point each time) ----
void BM_ApplyPoint_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  const auto p = RandomPoints(kBatch, kSeed + 2);
  std::vector<Vector3> out(kBatch);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) out[i] = a[i] * p[i];
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_ApplyPoint_DualQuaternion);

void BM_ApplyPoint_EigenQuaternionVector(benchmark::State& state) {
  const auto a = AsEigenQt(RandomPoses(kBatch, kSeed));
  const auto pts = RandomPoints(kBatch, kSeed + 2);
  std::vector<Eigen::Vector3d> p(kBatch), out(kBatch, Eigen::Vector3d::Zero());
  for (int i = 0; i < kBatch; ++i) p[i] = Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) out[i] = a[i].q * p[i] + a[i].t;
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_ApplyPoint_EigenQuaternionVector);

void BM_ApplyPoint_EigenIsometry(benchmark::State& state) {
  const auto a = AsIsometry(RandomPoses(kBatch, kSeed));
  const auto pts = RandomPoints(kBatch, kSeed + 2);
  std::vector<Eigen::Vector3d> p(kBatch), out(kBatch, Eigen::Vector3d::Zero());
  for (int i = 0; i < kBatch; ++i) p[i] = Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) out[i] = a[i] * p[i];
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_ApplyPoint_EigenIsometry);

// ---- apply one transform to 1e6 points ----
void BM_ApplyPoints1e6_DualQuaternion(benchmark::State& state) {
  const RigidTransform X = Ours(RandomPoses(1, kSeed))[0];
  const auto p = RandomPoints(kPoints, kSeed + 3);
  std::vector<Vector3> out(kPoints);
  for (auto _ : state) {
    const absl::Status s = X.TransformPoints(p, absl::MakeSpan(out));
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
}
BENCHMARK(BM_ApplyPoints1e6_DualQuaternion)->Unit(benchmark::kMillisecond);

// Eigen's Transform * Matrix3Xd (the library's own bulk form).
void BM_ApplyPoints1e6_EigenIsometry(benchmark::State& state) {
  const Eigen::Isometry3d X = AsIsometry(RandomPoses(1, kSeed))[0];
  const auto pts = RandomPoints(kPoints, kSeed + 3);
  Eigen::Matrix3Xd p(3, kPoints);
  Eigen::Matrix3Xd out = Eigen::Matrix3Xd::Zero(3, kPoints);  // touched: no page faults timed
  for (int i = 0; i < kPoints; ++i) p.col(i) << pts[i].x, pts[i].y, pts[i].z;
  for (auto _ : state) {
    out.noalias() = X * p;
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
}
BENCHMARK(BM_ApplyPoints1e6_EigenIsometry)->Unit(benchmark::kMillisecond);

// The same with the rotation and translation applied as two vectorised expressions.
void BM_ApplyPoints1e6_EigenIsometryLinearPlusTranslation(benchmark::State& state) {
  const Eigen::Isometry3d X = AsIsometry(RandomPoses(1, kSeed))[0];
  const auto pts = RandomPoints(kPoints, kSeed + 3);
  Eigen::Matrix3Xd p(3, kPoints);
  Eigen::Matrix3Xd out = Eigen::Matrix3Xd::Zero(3, kPoints);  // touched: no page faults timed
  for (int i = 0; i < kPoints; ++i) p.col(i) << pts[i].x, pts[i].y, pts[i].z;
  for (auto _ : state) {
    out.noalias() = X.linear() * p;
    out.colwise() += X.translation();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
}
BENCHMARK(BM_ApplyPoints1e6_EigenIsometryLinearPlusTranslation)->Unit(benchmark::kMillisecond);

// A loop of Isometry3d * Vector3d over the points.
void BM_ApplyPoints1e6_EigenIsometryLoop(benchmark::State& state) {
  const Eigen::Isometry3d X = AsIsometry(RandomPoses(1, kSeed))[0];
  const auto pts = RandomPoints(kPoints, kSeed + 3);
  std::vector<Eigen::Vector3d> p(kPoints), out(kPoints, Eigen::Vector3d::Zero());
  for (int i = 0; i < kPoints; ++i) p[i] = Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z);
  for (auto _ : state) {
    for (int i = 0; i < kPoints; ++i) out[i] = X * p[i];
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
}
BENCHMARK(BM_ApplyPoints1e6_EigenIsometryLoop)->Unit(benchmark::kMillisecond);

// ---- normalise ----
void BM_Normalize_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  std::vector<RigidTransform> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = a[i].Normalized();
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Normalize_DualQuaternion);

void BM_Normalize_EigenQuaternion(benchmark::State& state) {
  const auto a = AsEigenQt(RandomPoses(kBatch, kSeed));
  std::vector<EigenQt> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i].q = a[i].q.normalized();
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_Normalize_EigenQuaternion);

// ---- interpolation at tau = 0.3 ----
void BM_ScLerp_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  const auto b = Ours(RandomPoses(kBatch, kSeed + 1));
  std::vector<RigidTransform> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = RigidTransform::ScLerp(a[i], b[i], 0.3);
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_ScLerp_DualQuaternion);

void BM_SlerpLerp_DualQuaternion(benchmark::State& state) {
  const auto a = Ours(RandomPoses(kBatch, kSeed));
  const auto b = Ours(RandomPoses(kBatch, kSeed + 1));
  std::vector<RigidTransform> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) c[i] = RigidTransform::SlerpLerp(a[i], b[i], 0.3);
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_SlerpLerp_DualQuaternion);

// Eigen has no screw interpolation: its nearest equivalent is slerp + lerp.
void BM_SlerpLerp_EigenQuaternionVector(benchmark::State& state) {
  const auto a = AsEigenQt(RandomPoses(kBatch, kSeed));
  const auto b = AsEigenQt(RandomPoses(kBatch, kSeed + 1));
  std::vector<EigenQt> c(a);
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) {
      c[i].q = a[i].q.slerp(0.3, b[i].q);
      c[i].t = 0.7 * a[i].t + 0.3 * b[i].t;
    }
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_SlerpLerp_EigenQuaternionVector);

}  // namespace
}  // namespace frametree

BENCHMARK_MAIN();
