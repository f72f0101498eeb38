#include "frametree/core/frame_tree.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include "absl/base/attributes.h"
#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/cord.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/status_macros.h"

// The path product has an AVX2 form chosen at run time on x86-64 (an ordinary branch on a flag
// set once, not an ifunc, so it is safe under the sanitizers too).
#if defined(__x86_64__) && defined(__GNUC__)
#define FRAMETREE_TREE_AVX2 1
#else
#define FRAMETREE_TREE_AVX2 0
#endif

// Whether ThreadSanitizer instruments this build (GCC's macro, or Clang's feature test).
#if defined(__SANITIZE_THREAD__)
#define FRAMETREE_TREE_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define FRAMETREE_TREE_TSAN 1
#endif
#endif
#ifndef FRAMETREE_TREE_TSAN
#define FRAMETREE_TREE_TSAN 0
#endif

// The vector helpers of the lookup (below) take and return vectors by value inside this file
// only (they are inlined into one AVX2 function); the warning (GCC's and Clang's) that an AVX
// vector argument changes the calling convention does not apply to them.
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace frametree {

using tree_internal::FrameInfo;
using tree_internal::FrameNode;
using tree_internal::HistoryView;
using tree_internal::NameIndex;
using tree_internal::PersistentTable;
using tree_internal::SampleBuffer;

namespace {

constexpr char kOutOfRangePayloadUrl[] = "frametree/out_of_range";

// a - b, saturated to the int64 range.
TimeNs SaturatingSub(TimeNs a, TimeNs b) {
  TimeNs out;
  if (__builtin_sub_overflow(a, b, &out)) {
    return b < 0 ? std::numeric_limits<TimeNs>::max() : std::numeric_limits<TimeNs>::min();
  }
  return out;
}

// (t - a) / (b - a) for a < t < b, exact differences (they may exceed int64 but not uint64).
double Fraction(TimeNs a, TimeNs t, TimeNs b) {
  const uint64_t num = static_cast<uint64_t>(t) - static_cast<uint64_t>(a);
  const uint64_t den = static_cast<uint64_t>(b) - static_cast<uint64_t>(a);
  return static_cast<double>(num) / static_cast<double>(den);
}

// Capacity of a new sample buffer for `live` samples and growth room: about 25 % slack, so
// appends are amortised O(1) and a full edge wastes at most a quarter of its samples' bytes.
uint32_t GrownCapacity(uint32_t live, int32_t max_samples) {
  const uint64_t want = static_cast<uint64_t>(live) + live / 4 + 1;
  const uint64_t cap = static_cast<uint64_t>(max_samples) + max_samples / 4 + 1;
  return static_cast<uint32_t>(std::max<uint64_t>(std::min(want, cap), live + 1));
}

int ChangeRank(ChangeKind kind) {
  switch (kind) {
    case ChangeKind::kUpdated:
      return 0;
    case ChangeKind::kReparented:
    case ChangeKind::kRetyped:
      return 1;
    case ChangeKind::kCreated:
    case ChangeKind::kDeleted:
    case ChangeKind::kExpired:
      return 2;
  }
  return 0;
}

// A dynamic edge's samples as one revision sees them: the node's view plus the slots appended
// after it (by commits that changed no node) whose revision tag is <= that revision, trimmed
// by the edge's limits as each of those commits trimmed it.
struct EdgeView {
  const SampleBuffer* buffer = nullptr;
  uint32_t begin = 0;
  uint32_t end = 0;

  uint32_t size() const { return end - begin; }
  bool empty() const { return end == begin; }
  const TimeNs* stamps() const { return buffer->stamps() + begin; }
  TimeNs stamp(uint32_t i) const { return buffer->stamps()[begin + i]; }
  const RigidTransform& pose(uint32_t i) const { return buffer->poses()[begin + i]; }
  TimeNs oldest() const { return stamp(0); }
  TimeNs newest() const { return stamp(size() - 1); }
  // The last slot's revision and commit time (only when it is past the node's view).
  int64_t newest_revision() const { return buffer->revision(end - 1); }
  TimeNs newest_arrival() const { return buffer->arrivals()[end - 1]; }
};

// The end of the slots of `h` visible at `revision`, given the buffer's current size: slots
// after h.end carry increasing tags, so the visible ones are a prefix of them.
inline uint32_t VisibleEnd(const HistoryView& h, uint32_t size, int64_t revision) {
  const SampleBuffer* b = h.buffer.get();
  if (size == h.end || b->revision(size - 1) <= revision) return size;
  uint32_t lo = h.end, hi = size - 1;  // the first slot with a tag > revision is in [lo, hi]
  while (lo < hi) {
    const uint32_t mid = lo + (hi - lo) / 2;
    if (b->revision(mid) <= revision) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  return lo;
}

// The window and count trim of a view whose newest slot is end - 1 (stamps strictly increase
// after the node's view, so trimming once equals trimming after every append).
inline uint32_t TrimmedBegin(const SampleBuffer* b, uint32_t begin, uint32_t end,
                             const HistoryLimits& limits) {
  const TimeNs* stamps = b->stamps();
  const TimeNs cutoff = SaturatingSub(stamps[end - 1], limits.window_ns);
  begin = static_cast<uint32_t>(std::lower_bound(stamps + begin, stamps + end, cutoff) - stamps);
  const uint32_t max = static_cast<uint32_t>(limits.max_samples);
  if (end - begin > max) begin = end - max;
  return begin;
}

EdgeView ResolveHistory(const FrameNode& n, int64_t revision) {
  const HistoryView& h = n.history;
  EdgeView v;
  if (!h.buffer) return v;
  v.buffer = h.buffer.get();
  v.begin = h.begin;
  v.end = h.end;
  const uint32_t size = v.buffer->size();
  if (size == h.end) return v;
  v.end = VisibleEnd(h, size, revision);
  if (v.end != h.end) v.begin = TrimmedBegin(v.buffer, h.begin, v.end, n.info->history);
  return v;
}

// The frame's last modifying revision and last pose arrival as `revision` sees them.
int64_t ModifiedAt(const FrameNode& n, const EdgeView& v) {
  return v.end > n.history.end ? v.newest_revision() : n.modified_revision;
}
TimeNs ArrivalAt(const FrameNode& n, const EdgeView& v) {
  return v.end > n.history.end ? v.newest_arrival() : n.last_arrival_ns;
}

}  // namespace

std::optional<OutOfRangeDetail> GetOutOfRangeDetail(const absl::Status& status) {
  if (status.code() != absl::StatusCode::kOutOfRange) return std::nullopt;
  auto payload = status.GetPayload(kOutOfRangePayloadUrl);  // absl::optional here
  if (!payload.has_value()) return std::nullopt;
  OutOfRangeDetail detail;
  for (absl::string_view part : absl::StrSplit(std::string(*payload), ';')) {
    if (absl::ConsumePrefix(&part, "edges=")) {
      for (absl::string_view e : absl::StrSplit(part, ',', absl::SkipEmpty())) {
        detail.edges.emplace_back(e);
      }
    } else if (absl::ConsumePrefix(&part, "time_ns=")) {
      TimeNs t;
      if (absl::SimpleAtoi(part, &t)) detail.time_ns = t;
    }
  }
  return detail;
}

// ---------------------------------------------------------------------------------------------
// Snapshot: reads.

absl::Status Snapshot::NotFound(absl::string_view name, absl::string_view role) const {
  return absl::NotFoundError(
      absl::StrCat(role, " frame '", name, "' does not exist (revision ", revision_, ")"));
}

int64_t Snapshot::ModifiedRevision(FrameId id) const {
  if (id < 0 || id >= nodes_.size()) return 0;
  const FrameNode& n = nodes_[id];
  if (!n.alive) return 0;
  return n.kind == FrameKind::kDynamic ? ModifiedAt(n, ResolveHistory(n, revision_))
                                       : n.modified_revision;
}

namespace {

// ---- Interpolation on raw unit dual quaternions (the lookup's hot path) ----
// The same curves as RigidTransform::ScLerp / SlerpLerp, with one atan2 and one sincos per
// edge and no intermediate factories; the conformance vectors check both against the oracle.

// Hamilton product written out, forced inline (GCC otherwise keeps it out of line here).
ABSL_ATTRIBUTE_ALWAYS_INLINE inline Quaternion QMul(const Quaternion& a, const Quaternion& b) {
  const double aw = a.w(), ax = a.x(), ay = a.y(), az = a.z();
  const double bw = b.w(), bx = b.x(), by = b.y(), bz = b.z();
  return Quaternion(aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw);
}

// Q₁Q₂ = r₁r₂ + ε(r₁d₂ + d₁r₂), scalar and inline so the compiler can interleave independent
// products.
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuaternion Mul(const DualQuaternion& p,
                                                       const DualQuaternion& q) {
  return DualQuaternion(QMul(p.real(), q.real()),
                        QMul(p.real(), q.dual()) + QMul(p.dual(), q.real()));
}

// The rotation part of a unit dual quaternion relative to another, r_a† r_b, on the shorter
// path (w >= 0).
inline Quaternion ShortRelative(const Quaternion& a, const Quaternion& b) {
  const Quaternion rel = a.Conjugate() * b;
  return rel.w() < 0 ? -rel : rel;
}

// Q_a (Q_a† Q_b')^τ through the dual-angle form Q = cos φ̂ + n̂ sin φ̂ (φ̂ = φ + ερ,
// n̂ = n + εm), for which Q^τ = cos τφ̂ + n̂ sin τφ̂.
DualQuaternion ScLerpDq(const DualQuaternion& a, const DualQuaternion& b, double tau) {
  DualQuaternion rel = Mul(a.QuaternionConjugate(), b);
  if (rel.real().w() < 0) rel = -rel;
  const Quaternion& r = rel.real();
  const Quaternion& d = rel.dual();
  const Vector3 v = r.vec();
  const double s = v.Norm();  // sin φ
  if (s < 1e-100) {
    // No rotation (to far below round-off): a pure translation, Q^τ = 1 + ετ d to first
    // order in the (vanishing) angle.
    return Mul(a, DualQuaternion(Quaternion(1, v * tau), d * tau));
  }
  const double phi = std::atan2(s, r.w());
  const double inv_s = 1.0 / s;
  const Vector3 n = v * inv_s;
  const double rho = -d.w() * inv_s;                        // half the pitch distance
  const Vector3 m = (d.vec() - n * (rho * r.w())) * inv_s;  // moment part of the axis
  double sn, c;
  sincos(tau * phi, &sn, &c);
  const double trho = tau * rho;
  return Mul(
      a, DualQuaternion(Quaternion(c, n * sn), Quaternion(-trho * sn, n * (trho * c) + m * sn)));
}

using EdgeList = absl::InlinedVector<FrameId, 64>;

// Translation t = 2 vec(d r†) of a unit dual quaternion.
inline Vector3 TranslationOf(const DualQuaternion& q) {
  const Quaternion& r = q.real();
  const Quaternion& d = q.dual();
  const Vector3 u = r.vec();
  const Vector3 dv = d.vec();
  return (dv * r.w() - u * d.w() + u.Cross(dv)) * 2.0;
}

// tf2's curve: slerp of the rotations (shorter path), lerp of the translations.
DualQuaternion SlerpLerpDq(const DualQuaternion& a, const DualQuaternion& b, double tau) {
  const Quaternion rel = ShortRelative(a.real(), b.real());
  const Vector3 v = rel.vec();
  const double s = v.Norm();
  Quaternion r;
  if (s < 1e-100) {
    r = a.real() * Quaternion(1, v * tau);
  } else {
    double sn, c;
    sincos(tau * std::atan2(s, rel.w()), &sn, &c);
    r = a.real() * Quaternion(c, v * (sn / s));
  }
  const Vector3 t = TranslationOf(a) * (1.0 - tau) + TranslationOf(b) * tau;
  // d = ½ t r, t pure: ½(−t·u, w t + t × u).
  const Vector3 u = r.vec();
  return DualQuaternion(r, Quaternion(-0.5 * t.Dot(u), (t * r.w() + t.Cross(u)) * 0.5));
}

// X_PC of an edge at `time`, or false if it has no sample there (`h`: its samples at the
// snapshot's revision, for a dynamic edge).
inline bool EdgeValue(const FrameNode& node, const EdgeView& h, const LookupTime& time,
                      Interpolation interpolation, DualQuaternion* X_PC) {
  if (node.kind == FrameKind::kStatic) {
    *X_PC = node.static_X_PC().dual_quaternion();
    return true;
  }
  const uint32_t n = h.size();
  if (n == 0) return false;
  if (time.mode != LookupTime::Mode::kAt) {
    *X_PC = h.pose(n - 1).dual_quaternion();
    return true;
  }
  const TimeNs* stamps = h.stamps();
  const TimeNs t = time.time_ns;
  if (t < stamps[0] || t > stamps[n - 1]) return false;
  const uint32_t i = static_cast<uint32_t>(std::lower_bound(stamps, stamps + n, t) - stamps);
  if (stamps[i] == t) {
    *X_PC = h.pose(i).dual_quaternion();
    return true;
  }
  const double u = Fraction(stamps[i - 1], t, stamps[i]);
  const DualQuaternion& qa = h.pose(i - 1).dual_quaternion();
  const DualQuaternion& qb = h.pose(i).dual_quaternion();
  *X_PC = interpolation == Interpolation::kScLerp ? ScLerpDq(qa, qb, u) : SlerpLerpDq(qa, qb, u);
  return true;
}

// X_TS = X_NT⁻¹ X_NS as a RigidTransform, re-normalised once at the end: the rotation is
// normalised and the dual part rebuilt from it and the translation (the composed product is
// unit to round-off, so this only removes the drift of long chains).
RigidTransform Finish(const DualQuaternion& X_NT, const DualQuaternion& X_NS) {
  const Quaternion rt = X_NT.real().Conjugate();
  const DualQuaternion X(QMul(rt, X_NS.real()),
                         QMul(rt, X_NS.dual()) + QMul(X_NT.dual().Conjugate(), X_NS.real()));
  return RigidTransform::FromRotationTranslation(X.real(), TranslationOf(X));
}

}  // namespace

namespace {

// ---- The composition of a path ----
// The Hamilton product a b as a sum of four vectors, each a's component times a signed
// permutation of b:
//   a b = a_w (b_w, b_x, b_y, b_z) + a_x (-b_x, b_w, -b_z, b_y)
//       + a_y (-b_y, b_z, b_w, -b_x) + a_z (-b_z, -b_y, b_x, b_w),
// summed as (first + second) + (third + fourth). The scalar form (QMulS, any CPU) and the AVX2
// form (QMulV) do exactly these operations in this order, so they round alike: a lookup's
// answer depends neither on the CPU nor on which lookup path took it.
ABSL_ATTRIBUTE_ALWAYS_INLINE inline Quaternion QMulS(const Quaternion& a, const Quaternion& b) {
  const double aw = a.w(), ax = a.x(), ay = a.y(), az = a.z();
  const double bw = b.w(), bx = b.x(), by = b.y(), bz = b.z();
  return Quaternion(
      (aw * bw + ax * -bx) + (ay * -by + az * -bz), (aw * bx + ax * bw) + (ay * bz + az * -by),
      (aw * by + ax * -bz) + (ay * bw + az * bx), (aw * bz + ax * by) + (ay * -bx + az * bw));
}
// p q = p_r q_r + ε (p_r q_d + p_d q_r).
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuaternion MulS(const DualQuaternion& p,
                                                        const DualQuaternion& q) {
  return DualQuaternion(QMulS(p.real(), q.real()),
                        QMulS(p.real(), q.dual()) + QMulS(p.dual(), q.real()));
}

struct ScalarComposer {
  using Dq = DualQuaternion;
  static Dq Load(const DualQuaternion& q) { return q; }
  static DualQuaternion Store(const Dq& q) { return q; }
  static Dq Mul(const Dq& p, const Dq& q) { return MulS(p, q); }
};

// e[n-1] * ... * e[1] * e[0] (the edges collected walking up, so the product runs from the
// top of the path down). Four chains over contiguous runs hide each product's latency.
template <typename C>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuaternion ProductTopDownT(const DualQuaternion* const* e,
                                                                   int n) {
  using Dq = typename C::Dq;
  if (n == 0) return DualQuaternion::Identity();
  if (n < 8) {
    Dq acc = C::Load(*e[0]);
    for (int i = 1; i < n; ++i) acc = C::Mul(C::Load(*e[i]), acc);
    return C::Store(acc);
  }
  // Runs [0, q), [q, 2q), [2q, 3q), [3q, n).
  const int q = n / 4;
  Dq c0 = C::Load(*e[0]), c1 = C::Load(*e[q]), c2 = C::Load(*e[2 * q]), c3 = C::Load(*e[3 * q]);
  for (int i = 1; i < q; ++i) {
    c0 = C::Mul(C::Load(*e[i]), c0);
    c1 = C::Mul(C::Load(*e[q + i]), c1);
    c2 = C::Mul(C::Load(*e[2 * q + i]), c2);
    c3 = C::Mul(C::Load(*e[3 * q + i]), c3);
  }
  for (int i = 4 * q; i < n; ++i) c3 = C::Mul(C::Load(*e[i]), c3);
  return C::Store(C::Mul(C::Mul(c3, c2), C::Mul(c1, c0)));
}

DualQuaternion ProductTopDownScalar(const DualQuaternion* const* e, int n) {
  return ProductTopDownT<ScalarComposer>(e, n);
}

#if FRAMETREE_TREE_AVX2
// The same with 4-double vectors (the vector extensions GCC and Clang share), compiled for AVX2
// and chosen at run time when the CPU has it.
typedef double V4 __attribute__((vector_size(32)));
// An unaligned view of four doubles of a stored pose.
typedef double V4u __attribute__((vector_size(32), aligned(8), may_alias));

struct Dqv {
  V4 r, d;  // (w, x, y, z) of the real and dual parts
};
struct Permuted {
  V4 p0, p1, p2, p3;
};
ABSL_ATTRIBUTE_ALWAYS_INLINE inline Permuted Permute(V4 b) {
  return Permuted{b, __builtin_shufflevector(b, b, 1, 0, 3, 2) * V4{-1, 1, -1, 1},
                  __builtin_shufflevector(b, b, 2, 3, 0, 1) * V4{-1, 1, 1, -1},
                  __builtin_shufflevector(b, b, 3, 2, 1, 0) * V4{-1, -1, 1, 1}};
}
ABSL_ATTRIBUTE_ALWAYS_INLINE inline V4 QMulV(V4 a, const Permuted& b) {
  const V4 aw = __builtin_shufflevector(a, a, 0, 0, 0, 0);
  const V4 ax = __builtin_shufflevector(a, a, 1, 1, 1, 1);
  const V4 ay = __builtin_shufflevector(a, a, 2, 2, 2, 2);
  const V4 az = __builtin_shufflevector(a, a, 3, 3, 3, 3);
  return (aw * b.p0 + ax * b.p1) + (ay * b.p2 + az * b.p3);
}
struct VectorComposer {
  using Dq = Dqv;
  ABSL_ATTRIBUTE_ALWAYS_INLINE static Dq Load(const DualQuaternion& q) {
    static_assert(sizeof(DualQuaternion) == 8 * sizeof(double));
    // real (w, x, y, z) then dual (w, x, y, z), loaded straight into registers
    const V4u* p = reinterpret_cast<const V4u*>(&q);
    return Dqv{p[0], p[1]};
  }
  ABSL_ATTRIBUTE_ALWAYS_INLINE static DualQuaternion Store(const Dq& v) {
    return DualQuaternion(Quaternion(v.r[0], v.r[1], v.r[2], v.r[3]),
                          Quaternion(v.d[0], v.d[1], v.d[2], v.d[3]));
  }
  ABSL_ATTRIBUTE_ALWAYS_INLINE static Dq Mul(const Dq& p, const Dq& q) {
    const Permuted qr = Permute(q.r);
    const Permuted qd = Permute(q.d);
    return Dqv{QMulV(p.r, qr), QMulV(p.r, qd) + QMulV(p.d, qr)};
  }
};

__attribute__((target("avx2"))) DualQuaternion ProductTopDownAvx2(const DualQuaternion* const* e,
                                                                  int n) {
  return ProductTopDownT<VectorComposer>(e, n);
}

// Whether to use the AVX2 form: the CPU has it (tests may turn it off, see
// tree_internal::UseVectorPathProduct).
std::atomic<bool> g_use_avx2{[] {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") != 0;
}()};
#endif

DualQuaternion ProductTopDown(const DualQuaternion* const* e, int n) {
#if FRAMETREE_TREE_AVX2
  if (g_use_avx2.load(std::memory_order_relaxed)) return ProductTopDownAvx2(e, n);
#endif
  return ProductTopDownScalar(e, n);
}

}  // namespace

bool tree_internal::UseVectorPathProduct(bool on) {
#if FRAMETREE_TREE_AVX2
  static const bool kHaveAvx2 = g_use_avx2.load();
  g_use_avx2.store(on && kHaveAvx2);
  return on && kHaveAvx2;
#else
  (void)on;
  return false;
#endif
}

namespace {

constexpr int kFastPathEdges = 64;  // per side; longer paths take the slow path

// Uninitialised room for one interpolated edge value.
union EdgeSlot {
  EdgeSlot() {}
  DualQuaternion value;
};

}  // namespace

bool Snapshot::ComposeFast(FrameId target, FrameId source, const LookupTime& time,
                           Interpolation interpolation, LookupResult* result) const {
  const FrameNode* a = &nodes_[source];
  const FrameNode* b = &nodes_[target];
  // Edge values, as pointers to stored poses (or to interpolated values kept in `buf`).
  const DualQuaternion* side_s[kFastPathEdges];
  const DualQuaternion* side_t[kFastPathEdges];
  EdgeSlot buf_s[kFastPathEdges];
  EdgeSlot buf_t[kFastPathEdges];
  int ns = 0, nt = 0;
  TimeNs newest_min = std::numeric_limits<TimeNs>::max();
  bool any_dynamic = false;
  const bool at = time.mode == LookupTime::Mode::kAt;
  // Stores the edge value of `node`; false if it has none at `time`.
  auto edge = [&](const FrameNode* node, const DualQuaternion** slot, EdgeSlot* scratch) {
    if (node->kind == FrameKind::kStatic) {
      *slot = &node->newest_pose->dual_quaternion();
      return true;
    }
    if (!at) {
      const SampleBuffer* b = node->history.buffer.get();
      if (b == nullptr) return false;
      const uint32_t size = b->size();
      any_dynamic = true;
      if (size == node->history.end) {  // nothing appended since the node was built
        newest_min = std::min(newest_min, node->newest_stamp);
        *slot = &node->newest_pose->dual_quaternion();
      } else {
        const uint32_t end = VisibleEnd(node->history, size, revision_);
        newest_min = std::min(newest_min, b->stamps()[end - 1]);
        *slot = &b->poses()[end - 1].dual_quaternion();
      }
      return true;
    }
    if (!node->history.buffer) return false;
    if (!EdgeValue(*node, ResolveHistory(*node, revision_), time, interpolation, &scratch->value)) {
      return false;
    }
    *slot = &scratch->value;
    return true;
  };
  while (a->depth > b->depth) {
    if (ns == kFastPathEdges || !edge(a, &side_s[ns], &buf_s[ns])) return false;
    ++ns;
    a = &nodes_[a->parent];
  }
  while (b->depth > a->depth) {
    if (nt == kFastPathEdges || !edge(b, &side_t[nt], &buf_t[nt])) return false;
    ++nt;
    b = &nodes_[b->parent];
  }
  while (a != b) {
    if (a->parent == kNoFrame || ns == kFastPathEdges || nt == kFastPathEdges) return false;
    if (!edge(a, &side_s[ns], &buf_s[ns]) || !edge(b, &side_t[nt], &buf_t[nt])) return false;
    ++ns;
    ++nt;
    a = &nodes_[a->parent];
    b = &nodes_[b->parent];
  }
  result->X_TS = Finish(ProductTopDown(side_t, nt), ProductTopDown(side_s, ns));
  if (at) {
    result->time_ns = time.time_ns;
  } else if (any_dynamic) {
    result->time_ns = newest_min;
  }
  return true;
}

absl::StatusOr<LookupResult> Snapshot::Lookup(absl::string_view target, absl::string_view source,
                                              LookupTime time, LookupOptions options) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  return LookupResolved(t, s, time, options);
}

absl::StatusOr<LookupResult> Snapshot::Lookup(FrameId target, FrameId source, LookupTime time,
                                              LookupOptions options) const {
  if (target < 0 || target >= nodes_.size() || !nodes_[target].alive) {
    return absl::NotFoundError(absl::StrCat("target frame id ", target, " does not exist"));
  }
  if (source < 0 || source >= nodes_.size() || !nodes_[source].alive) {
    return absl::NotFoundError(absl::StrCat("source frame id ", source, " does not exist"));
  }
  return LookupResolved(target, source, time, options);
}

absl::StatusOr<LookupResult> Snapshot::LookupResolved(FrameId target, FrameId source,
                                                      LookupTime time,
                                                      const LookupOptions& options) const {
  LookupResult result;
  result.revision = revision_;
  if (target == source) {
    if (time.mode == LookupTime::Mode::kAt) result.time_ns = time.time_ns;
    if (options.want_path) result.path.push_back(Name(source));
    return result;
  }
  if (!options.want_path && time.mode != LookupTime::Mode::kLatestCommon &&
      ComposeFast(target, source, time, options.interpolation, &result)) {
    return result;
  }
  // The slow path: collect the path, resolve the time, report errors in walk order.
  // The path: edges from the source up to the nearest common ancestor, then from the target.
  EdgeList up_s, up_t;
  FrameId a = source, b = target;
  while (nodes_[a].depth > nodes_[b].depth) {
    up_s.push_back(a);
    a = nodes_[a].parent;
  }
  while (nodes_[b].depth > nodes_[a].depth) {
    up_t.push_back(b);
    b = nodes_[b].parent;
  }
  while (a != b) {
    if (nodes_[a].parent == kNoFrame) {
      return absl::FailedPreconditionError(
          absl::StrCat("frames '", Name(target), "' and '", Name(source),
                       "' are not connected: they are in different trees, with roots '", Name(b),
                       "' and '", Name(a), "' (revision ", revision_, ")"));
    }
    up_s.push_back(a);
    up_t.push_back(b);
    a = nodes_[a].parent;
    b = nodes_[b].parent;
  }
  const FrameId nca = a;

  // Resolve LATEST_COMMON to a time; check for edges with no samples.
  LookupTime eval = time;
  std::optional<TimeNs> newest_min;
  bool empty_edge = false;
  if (time.mode != LookupTime::Mode::kAt) {
    for (const EdgeList* side : {&up_s, &up_t}) {
      for (FrameId e : *side) {
        const FrameNode& n = nodes_[e];
        if (n.kind != FrameKind::kDynamic) continue;
        const EdgeView h = ResolveHistory(n, revision_);
        if (h.empty()) {
          empty_edge = true;
          continue;
        }
        const TimeNs newest = h.newest();
        if (!newest_min.has_value() || newest < *newest_min) newest_min = newest;
      }
    }
    result.time_ns = newest_min;
    if (time.mode == LookupTime::Mode::kLatestCommon && newest_min.has_value()) {
      eval = LookupTime::At(*newest_min);
    }
  } else {
    result.time_ns = time.time_ns;
  }

  // Evaluate and compose: X_NS = X_N,a_k ... X_a_1,S (left-multiplying while walking up).
  EdgeList offending;
  // Edge values in walk order, composed below as the fast walk composes them (ProductTopDown).
  std::vector<DualQuaternion> values_s, values_t;
  DualQuaternion X_PC;
  if (!empty_edge) {
    for (FrameId e : up_s) {
      if (EdgeValue(nodes_[e], ResolveHistory(nodes_[e], revision_), eval, options.interpolation,
                    &X_PC)) {
        values_s.push_back(X_PC);
      } else {
        offending.push_back(e);
      }
    }
    for (FrameId e : up_t) {
      if (EdgeValue(nodes_[e], ResolveHistory(nodes_[e], revision_), eval, options.interpolation,
                    &X_PC)) {
        values_t.push_back(X_PC);
      } else {
        offending.push_back(e);
      }
    }
  } else {
    for (const EdgeList* side : {&up_s, &up_t}) {
      for (FrameId e : *side) {
        if (nodes_[e].kind == FrameKind::kDynamic && ResolveHistory(nodes_[e], revision_).empty()) {
          offending.push_back(e);
        }
      }
    }
  }
  if (!offending.empty()) {
    const FrameNode& n = nodes_[offending[0]];
    const EdgeView h = ResolveHistory(n, revision_);
    const std::string& edge = Name(offending[0]);
    const std::string parent = n.parent == kNoFrame ? "" : Name(n.parent);
    std::string message = absl::StrCat("lookup of X_", Name(target), "_", Name(source));
    std::optional<TimeNs> used;
    if (eval.mode == LookupTime::Mode::kAt) {
      used = eval.time_ns;
      absl::StrAppend(&message, " at t = ", eval.time_ns, " ns");
      if (time.mode == LookupTime::Mode::kLatestCommon) {
        absl::StrAppend(&message, " (the latest common time of the path)");
      }
    } else {
      absl::StrAppend(&message, " (",
                      time.mode == LookupTime::Mode::kLatest ? "latest" : "latest common", ")");
    }
    absl::StrAppend(&message, ": edge '", edge, "' (parent '", parent, "') ");
    if (h.empty()) {
      absl::StrAppend(&message, "has no samples");
    } else {
      const TimeNs first = h.oldest(), last = h.newest();
      absl::StrAppend(&message, "has samples in [", first, ", ", last, "] ns; t is ",
                      eval.time_ns < first ? "before its first" : "after its last", " sample by ",
                      eval.time_ns < first ? SaturatingSub(first, eval.time_ns)
                                           : SaturatingSub(eval.time_ns, last),
                      " ns");
    }
    std::vector<std::string> names;
    for (FrameId e : offending) names.push_back(Name(e));
    if (names.size() > 1) {
      absl::StrAppend(&message, "; out-of-range edges in walk order: ", absl::StrJoin(names, ", "));
    }
    absl::StrAppend(&message, " (revision ", revision_, ")");
    absl::Status status = absl::OutOfRangeError(message);
    std::string payload = absl::StrCat("edges=", absl::StrJoin(names, ","));
    if (used.has_value()) absl::StrAppend(&payload, ";time_ns=", *used);
    status.SetPayload(kOutOfRangePayloadUrl, absl::Cord(payload));
    return status;
  }
  std::vector<const DualQuaternion*> ptrs;
  for (const DualQuaternion& v : values_s) ptrs.push_back(&v);
  for (const DualQuaternion& v : values_t) ptrs.push_back(&v);
  const int ns = static_cast<int>(values_s.size());
  result.X_TS = Finish(ProductTopDown(ptrs.data() + ns, static_cast<int>(values_t.size())),
                       ProductTopDown(ptrs.data(), ns));
  if (options.want_path) {
    for (FrameId e : up_s) result.path.push_back(Name(e));
    result.path.push_back(Name(nca));
    for (auto it = up_t.rbegin(); it != up_t.rend(); ++it) result.path.push_back(Name(*it));
  }
  return result;
}

absl::StatusOr<LookupResult> Snapshot::LookupTimeTravel(
    absl::string_view target, LookupTime target_time, absl::string_view source,
    LookupTime source_time, absl::string_view fixed, LookupOptions options) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  const FrameId f = Find(fixed);
  if (f == kNoFrame) return NotFound(fixed, "fixed");
  FRAMETREE_ASSIGN_OR_RETURN(LookupResult X_TF, LookupResolved(t, f, target_time, options));
  FRAMETREE_ASSIGN_OR_RETURN(LookupResult X_FS, LookupResolved(f, s, source_time, options));
  LookupResult result;
  result.revision = revision_;
  result.X_TS = X_TF.X_TS * X_FS.X_TS;
  result.time_ns = X_TF.time_ns;
  result.source_time_ns = X_FS.time_ns;
  if (options.want_path) {
    result.path = std::move(X_FS.path);  // source .. fixed
    result.path.insert(result.path.end(), X_TF.path.begin() + 1, X_TF.path.end());  // .. target
  }
  return result;
}

absl::StatusOr<std::vector<FrameId>> Snapshot::PathEdges(absl::string_view target,
                                                         absl::string_view source) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  std::vector<FrameId> up_s, up_t;
  FrameId a = s, b = t;
  while (nodes_[a].depth > nodes_[b].depth) {
    up_s.push_back(a);
    a = nodes_[a].parent;
  }
  while (nodes_[b].depth > nodes_[a].depth) {
    up_t.push_back(b);
    b = nodes_[b].parent;
  }
  while (a != b) {
    if (nodes_[a].parent == kNoFrame) {
      return absl::FailedPreconditionError(absl::StrCat(
          "frames '", target, "' and '", source, "' are in different trees, with roots '", Name(b),
          "' and '", Name(a), "' (revision ", revision_, ")"));
    }
    up_s.push_back(a);
    up_t.push_back(b);
    a = nodes_[a].parent;
    b = nodes_[b].parent;
  }
  up_s.insert(up_s.end(), up_t.begin(), up_t.end());
  return up_s;
}

namespace {

FrameRecord MakeRecord(const Snapshot& snap, const FrameNode& n, bool with_samples) {
  FrameRecord r;
  r.name = n.info->name;
  r.parent = n.parent == kNoFrame ? "" : snap.Name(n.parent);
  r.kind = n.kind;
  r.modified_revision = n.modified_revision;
  r.last_arrival_ns = n.last_arrival_ns;
  if (n.kind == FrameKind::kStatic) {
    r.samples.push_back(Sample{0, n.static_X_PC()});
  } else {
    const EdgeView h = ResolveHistory(n, snap.revision());
    r.modified_revision = ModifiedAt(n, h);
    r.last_arrival_ns = ArrivalAt(n, h);
    if (with_samples) {
      r.samples.reserve(h.size());
      for (uint32_t i = 0; i < h.size(); ++i) r.samples.push_back(Sample{h.stamp(i), h.pose(i)});
    }
  }
  r.ttl_ns = n.info->ttl_ns;
  r.history = n.info->history;
  r.authority = n.info->authority;
  r.depth = n.depth;
  r.child_count = n.child_count;
  return r;
}

}  // namespace

absl::StatusOr<FrameRecord> Snapshot::GetFrame(absl::string_view name, bool with_samples) const {
  const FrameId id = Find(name);
  if (id == kNoFrame) return NotFound(name, "the");
  return MakeRecord(*this, nodes_[id], with_samples);
}

std::optional<Sample> Snapshot::NewestSample(absl::string_view name) const {
  const FrameId id = Find(name);
  if (id == kNoFrame) return std::nullopt;
  const FrameNode& n = nodes_[id];
  if (n.kind == FrameKind::kStatic) return Sample{0, n.static_X_PC()};
  const EdgeView h = ResolveHistory(n, revision_);
  if (h.empty()) return std::nullopt;
  const uint32_t last = h.size() - 1;
  return Sample{h.stamp(last), h.pose(last)};
}

absl::StatusOr<std::vector<FrameRecord>> Snapshot::ListFrames(absl::string_view subtree_root,
                                                              bool with_samples) const {
  FrameId root = kNoFrame;
  if (!subtree_root.empty()) {
    root = Find(subtree_root);
    if (root == kNoFrame) return NotFound(subtree_root, "subtree root");
  }
  std::vector<FrameRecord> out;
  for (FrameId i = 0; i < nodes_.size(); ++i) {
    const FrameNode& n = nodes_[i];
    if (!n.alive) continue;
    if (root != kNoFrame) {
      FrameId a = i;
      while (a != kNoFrame && a != root) a = nodes_[a].parent;
      if (a != root) continue;
    }
    out.push_back(MakeRecord(*this, n, with_samples));
  }
  std::sort(out.begin(), out.end(),
            [](const FrameRecord& x, const FrameRecord& y) { return x.name < y.name; });
  return out;
}

std::size_t tree_internal::NameIndex::AllocatedBytes() const {
  std::size_t bytes = sizeof(*this);
  for (const auto& s : shards_) {
    bytes += sizeof(Shard) + s->capacity() * (sizeof(std::pair<std::string, FrameId>) + 1);
    for (const auto& [name, id] : *s) {
      if (name.capacity() > 15) bytes += name.capacity() + 1;
    }
  }
  return bytes;
}

std::size_t Snapshot::ApproximateBytes() const {
  std::size_t bytes = sizeof(*this) + nodes_.AllocatedBytes() + names_->AllocatedBytes();
  for (FrameId i = 0; i < nodes_.size(); ++i) {
    const FrameNode& n = nodes_[i];
    if (!n.alive) continue;
    if (n.history.buffer) bytes += n.history.buffer->AllocatedBytes();
    if (n.static_pose) bytes += n.static_pose->AllocatedBytes();
    bytes += sizeof(FrameInfo) + 16;  // the info block and its control block
    if (n.info->name.capacity() > 15) bytes += n.info->name.capacity() + 1;
  }
  return bytes;
}

// ---------------------------------------------------------------------------------------------
// TreeWriter: builds the next snapshot from a base, one operation at a time. Any error
// abandons the writer; the base is never modified (appends to a shared sample buffer go past
// every published view, see SampleBuffer).

// The field an error message names ("ops[3]", "ops[3].poses[1]"), formatted only on error.
struct FieldName {
  std::size_t op;
  int pose = -1;
  std::string str() const {
    return pose < 0 ? absl::StrCat("ops[", op, "]")
                    : absl::StrCat("ops[", op, "].poses[", pose, "]");
  }
};

absl::Status CheckName(absl::string_view name, const FieldName& field, absl::string_view suffix) {
  if (ValidateFrameName(name, "").ok()) return absl::OkStatus();
  return ValidateFrameName(name, absl::StrCat(field.str(), suffix));
}

// In-place appends to sample buffers shared with the base, with each buffer's size before the
// append, so that discarded staged revisions can be undone (FrameTree::DiscardStaged).
using AppendLog = std::vector<std::pair<tree_internal::SampleRef, uint32_t>>;

class TreeWriter {
 public:
  TreeWriter(const Snapshot& base, const FrameTreeOptions& options, std::vector<FrameId>* free_ids,
             int64_t revision, TimeNs commit_time, absl::string_view authority, bool expiry,
             AppendLog* append_log = nullptr)
      : options_(options),
        append_log_(append_log),
        free_ids_(free_ids),
        nodes_(base.nodes_),
        names_(base.names_),
        frame_count_(base.frame_count_),
        revision_(revision),
        commit_time_(commit_time),
        authority_(authority),
        expiry_(expiry) {}

  absl::Status Apply(FrameOp& op, std::size_t index) {
    const FieldName field{index};
    if (auto* put = std::get_if<PutFrame>(&op)) return ApplyPut(*put, field);
    if (auto* move = std::get_if<MoveFrame>(&op)) return ApplyMove(*move, field);
    return ApplyDelete(std::get<DeleteFrame>(op), field);
  }

  // Deletes the frames whose TTL elapsed at `now`; appends the DeleteFrames to `ops`.
  void Expire(TimeNs now, std::vector<FrameOp>* ops) {
    std::vector<FrameId> expired;
    for (FrameId i = 0; i < nodes_.size(); ++i) {
      const FrameNode& n = nodes_.Get(i);
      if (!n.alive || n.kind != FrameKind::kDynamic || !n.info->ttl_ns.has_value()) continue;
      const TimeNs arrival = ArrivalAt(n, ResolveHistory(n, std::numeric_limits<int64_t>::max()));
      if (SaturatingSub(now, arrival) >= *n.info->ttl_ns) expired.push_back(i);
    }
    for (FrameId id : expired) {
      if (!nodes_.Get(id).alive) continue;  // already gone with an expired ancestor
      ops->push_back(DeleteFrame{nodes_.Get(id).info->name, true});
      DeleteSubtree(id);
    }
  }

  // Restore: creates a frame from a record (parents first).
  absl::Status Restore(const FrameRecord& r) {
    FRAMETREE_RETURN_IF_ERROR(ValidateFrameName(r.name, "frames[].name"));
    if (Find(r.name) != kNoFrame) {
      return absl::InvalidArgumentError(absl::StrCat("frame '", r.name, "' appears twice"));
    }
    FrameId parent = kNoFrame;
    if (!r.parent.empty()) {
      parent = Find(r.parent);
      if (parent == kNoFrame) {
        return absl::NotFoundError(
            absl::StrCat("parent '", r.parent, "' of frame '", r.name, "' does not exist"));
      }
    }
    auto info = std::make_shared<FrameInfo>();
    info->name = r.name;
    info->authority = r.authority;
    info->ttl_ns = r.ttl_ns;
    info->history = r.history;
    FRAMETREE_RETURN_IF_ERROR(ValidateLimits(info->history, r.name));
    const FrameId id = Create(r.name, parent, r.kind, std::move(info));
    FrameNode& n = MutableNode(id);
    n.modified_revision = r.modified_revision;
    n.last_arrival_ns = r.last_arrival_ns;
    if (r.kind == FrameKind::kStatic) {
      if (r.samples.size() != 1) {
        return absl::InvalidArgumentError(
            absl::StrCat("static frame '", r.name, "' needs exactly one sample"));
      }
      n.set_static_X_PC(r.samples[0].X_PC);
    } else if (!r.samples.empty()) {
      auto buf = SampleBuffer::Create(
          GrownCapacity(static_cast<uint32_t>(r.samples.size()), n.info->history.max_samples),
          revision_);
      for (std::size_t i = 0; i < r.samples.size(); ++i) {
        if (i > 0 && r.samples[i].stamp_ns <= r.samples[i - 1].stamp_ns) {
          return absl::InvalidArgumentError(
              absl::StrCat("samples of frame '", r.name, "' are not strictly increasing"));
        }
        buf->Append(r.samples[i].stamp_ns, r.samples[i].X_PC, revision_, r.last_arrival_ns);
      }
      n.history = HistoryView{std::move(buf), 0, static_cast<uint32_t>(r.samples.size())};
    }
    return absl::OkStatus();
  }

  // The fast path of a batch that only appends samples to existing dynamic frames (same
  // parent and kind, the same settings and authority, every stamp newer than the frame's
  // newest, room in its buffer, each frame once): no node changes, so the next snapshot shares
  // the base's nodes and names, and each new sample is appended in place tagged with
  // `revision` (older snapshots do not see it). Returns nullptr, having changed nothing, when
  // the batch does not qualify (the general writer then applies it, with the same result).
  // `id_cache`: the frame ids the previous batches' ops had, by position (a hint, checked).
  // `spares`: snapshots to reuse (one is taken when the batch qualifies). `changes` may hold
  // a reused event's entries: they are overwritten in place (their strings keep capacity).
  static std::shared_ptr<Snapshot> FastAppend(const Snapshot& base, WriteBatch& batch,
                                              int64_t revision, TimeNs now, AppendLog* log,
                                              std::vector<FrameChange>* changes,
                                              std::vector<FrameId>* id_cache,
                                              std::vector<std::shared_ptr<Snapshot>>* spares) {
    absl::InlinedVector<SampleBuffer*, 16> buffers;
    absl::InlinedVector<FrameId, 16> ids;
    for (const FrameOp& op : batch.ops) {
      const PutFrame* put = std::get_if<PutFrame>(&op);
      if (put == nullptr || put->kind != FrameKind::kDynamic || put->poses.empty()) {
        return nullptr;
      }
      const std::size_t k = ids.size();
      FrameId id = k < id_cache->size() ? (*id_cache)[k] : kNoFrame;
      if (id == kNoFrame || id >= base.nodes_.size() || !base.nodes_[id].alive ||
          base.nodes_[id].info->name != put->name) {
        id = base.names_->Find(put->name);
        if (id == kNoFrame) return nullptr;
        if (k < id_cache->size()) {
          (*id_cache)[k] = id;
        } else if (k < 256) {
          id_cache->push_back(id);
        }
      }
      const FrameNode& n = base.nodes_[id];
      if (n.kind != FrameKind::kDynamic) return nullptr;
      if (n.parent == kNoFrame ? !put->parent.empty() : base.Name(n.parent) != put->parent) {
        return nullptr;
      }
      const FrameInfo& info = *n.info;
      if (info.authority != batch.authority) return nullptr;
      if (put->ttl_ns.has_value()) {
        if (*put->ttl_ns < 0) return nullptr;
        const std::optional<TimeNs> ttl = *put->ttl_ns > 0 ? put->ttl_ns : std::optional<TimeNs>();
        if (ttl != info.ttl_ns) return nullptr;
      }
      if (put->history.has_value() && (put->history->window_ns != info.history.window_ns ||
                                       put->history->max_samples != info.history.max_samples)) {
        return nullptr;
      }
      SampleBuffer* b = n.history.buffer.get();
      if (b == nullptr || !b->CanTag(revision)) return nullptr;
      const uint32_t size = b->size();  // the writer sees every slot
      if (static_cast<uint64_t>(size) + put->poses.size() > b->capacity()) return nullptr;
      TimeNs newest = b->stamps()[size - 1];
      for (const PoseInput& p : put->poses) {
        const TimeNs t = p.stamp_ns.value_or(now);
        if (t <= newest) return nullptr;
        newest = t;
      }
      ids.push_back(id);
      buffers.push_back(b);
    }
    if (ids.size() > 1) {
      absl::InlinedVector<FrameId, 16> sorted = ids;
      std::sort(sorted.begin(), sorted.end());
      if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) return nullptr;
    }
    // Nothing below can fail.
    const std::size_t n = batch.ops.size();
    const std::size_t reused = std::min(changes->size(), n);
    changes->resize(reused);
    if (changes->capacity() < n) changes->reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      PutFrame& put = std::get<PutFrame>(batch.ops[i]);
      SampleBuffer* b = buffers[i];
      if (log != nullptr) log->emplace_back(base.nodes_[ids[i]].history.buffer, b->size());
      for (PoseInput& p : put.poses) {
        if (!p.stamp_ns.has_value()) p.stamp_ns = now;  // recorded in the event
        b->Append(*p.stamp_ns, p.X_PC, revision, now);
      }
      if (i < reused) {
        // A publisher sends the same frames every tick, so a reused entry often names them
        // already (comparing is cheaper than copying).
        FrameChange& c = (*changes)[i];
        if (c.frame != put.name) c.frame.assign(put.name);
        c.kind = ChangeKind::kUpdated;
        if (c.parent != put.parent) c.parent.assign(put.parent);
      } else {
        changes->push_back(FrameChange{put.name, ChangeKind::kUpdated, put.parent});
      }
    }
    return SharingSnapshot(base, revision, now, spares);
  }

  // A snapshot at `revision` that shares `base`'s node table and names (its event still to be
  // set): a spare one refilled, or a new one.
  static std::shared_ptr<Snapshot> SharingSnapshot(const Snapshot& base, int64_t revision,
                                                   TimeNs now,
                                                   std::vector<std::shared_ptr<Snapshot>>* spares) {
    std::shared_ptr<Snapshot> snap;
    if (!spares->empty()) {
      snap = std::move(spares->back());
      spares->pop_back();
    } else {
      snap = std::make_shared<Snapshot>(Snapshot::Key());
    }
    snap->revision_ = revision;
    snap->commit_time_ns_ = now;
    snap->frame_count_ = base.frame_count_;
    snap->nodes_ = base.nodes_;
    snap->names_ = base.names_;
    return snap;
  }

  std::vector<FrameChange> TakeChanges() {
    for (std::size_t i = 0; i < changes_.size(); ++i) {
      FrameChange& c = changes_[i];
      // The id of the last change recorded: a frame whose strongest change is not a deletion
      // is alive under it (ids change only by a deletion and a creation, both recorded).
      const FrameId id = change_ids_[i];
      // A deleted frame keeps the last parent its deletion recorded.
      if (id != kNoFrame && c.kind != ChangeKind::kDeleted && c.kind != ChangeKind::kExpired) {
        const FrameId p = nodes_.Get(id).parent;
        c.parent = p == kNoFrame ? "" : nodes_.Get(p).info->name;
      }
    }
    return std::move(changes_);
  }
  bool empty() const { return changes_.empty(); }
  void ReserveChanges(std::size_t n) {
    changes_.reserve(n);
    change_ids_.reserve(n);
  }

  // A writer abandoned on an error undoes its in-place appends: their slots carry the
  // revision number the next commit will use.
  ~TreeWriter() {
    for (auto it = own_appends_.rbegin(); it != own_appends_.rend(); ++it) {
      it->first->Truncate(it->second);
    }
  }
  TreeWriter(const TreeWriter&) = delete;
  TreeWriter& operator=(const TreeWriter&) = delete;

  std::shared_ptr<Snapshot> Finish(std::shared_ptr<const ChangeEvent> event) {
    // The appends stay; a staged revision's are logged so that DiscardStaged can undo them.
    if (append_log_ != nullptr) {
      for (auto& a : own_appends_) append_log_->push_back(std::move(a));
    }
    own_appends_.clear();
    nodes_.ForEachOwned([](FrameNode& n) {
      n.newest_pose = nullptr;
      n.newest_stamp = 0;
      if (!n.alive) return;
      if (n.kind == FrameKind::kStatic) {
        n.newest_pose = &n.static_X_PC();
      } else if (!n.history.empty()) {
        n.newest_pose = &n.history.pose(n.history.size() - 1);
        n.newest_stamp = n.history.newest();
      }
    });
    auto snap = std::make_shared<Snapshot>(Snapshot::Key());
    snap->revision_ = revision_;
    snap->commit_time_ns_ = commit_time_;
    snap->frame_count_ = frame_count_;
    snap->nodes_ = std::move(nodes_).Build();
    snap->names_ = owned_names_ ? std::shared_ptr<const NameIndex>(std::move(owned_names_))
                                : std::move(names_);
    snap->event_ = std::move(event);
    // Ids freed by this write become reusable; the ones taken are removed.
    free_ids_->resize(free_ids_->size() - taken_ids_);
    free_ids_->insert(free_ids_->end(), freed_ids_.begin(), freed_ids_.end());
    return snap;
  }

 private:
  FrameId Find(absl::string_view name) const {
    return owned_names_ ? owned_names_->Find(name) : names_->Find(name);
  }
  // Brings a node's view up to the writer's base revision: the slots appended after it (by
  // commits that changed no node) join it, with the trim they caused and the revision and
  // commit time of the last of them. Every slot of a buffer is visible to the writer (the
  // slots of discarded staged revisions are truncated when they are discarded).
  static void Normalize(FrameNode& n) {
    if (!n.alive || n.kind != FrameKind::kDynamic || !n.history.buffer) return;
    HistoryView& h = n.history;
    const uint32_t size = h.buffer->size();
    if (size == h.end) return;
    n.modified_revision = h.buffer->revision(size - 1);
    n.last_arrival_ns = h.buffer->arrivals()[size - 1];
    h.begin = TrimmedBegin(h.buffer.get(), h.begin, size, n.info->history);
    h.end = size;
  }
  // A writable node (normalized when its chunk is first copied, before any change).
  FrameNode& MutableNode(FrameId id) { return nodes_.Mutable(id, Normalize); }
  NameIndex& MutableNames() {
    if (!owned_names_) owned_names_ = std::make_shared<NameIndex>(*names_);
    return *owned_names_;
  }
  const std::string& NameOf(FrameId id) const { return nodes_.Get(id).info->name; }

  // `id`: the frame's id after the change (kNoFrame for a deletion).
  // `last_parent`: for a deletion, the frame's parent before it (kept in the change).
  void Record(const std::string& frame, FrameId id, ChangeKind kind,
              std::string last_parent = std::string()) {
    if (expiry_ && kind == ChangeKind::kDeleted) kind = ChangeKind::kExpired;
    // Small batches search the list; larger ones index it by name.
    constexpr std::size_t kLinear = 8;
    std::size_t at = changes_.size();
    if (changes_.size() <= kLinear) {
      for (std::size_t i = 0; i < changes_.size(); ++i) {
        if (changes_[i].frame == frame) {
          at = i;
          break;
        }
      }
    } else {
      if (change_index_.empty()) {
        for (std::size_t i = 0; i < changes_.size(); ++i) change_index_[changes_[i].frame] = i;
      }
      auto it = change_index_.find(frame);
      if (it != change_index_.end()) at = it->second;
    }
    if (at == changes_.size()) {
      changes_.push_back(FrameChange{frame, kind, std::move(last_parent)});
      change_ids_.push_back(id);
      if (!change_index_.empty()) change_index_[frame] = at;
      return;
    }
    change_ids_[at] = id;
    if (id == kNoFrame) changes_[at].parent = std::move(last_parent);
    if (ChangeRank(kind) >= ChangeRank(changes_[at].kind)) {
      changes_[at].kind = kind;
    }
  }

  std::shared_ptr<const FrameInfo> InfoWithAuthority(const std::shared_ptr<const FrameInfo>& info) {
    if (info->authority == authority_) return info;
    auto copy = std::make_shared<FrameInfo>(*info);
    copy->authority = std::string(authority_);
    return copy;
  }

  static absl::Status ValidateLimits(const HistoryLimits& h, absl::string_view where) {
    if (h.window_ns <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": history.window_ns must be > 0, got ", h.window_ns));
    }
    if (h.max_samples < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": history.max_samples must be >= 1, got ", h.max_samples));
    }
    return absl::OkStatus();
  }

  FrameId Create(const std::string& name, FrameId parent, FrameKind kind,
                 std::shared_ptr<const FrameInfo> info) {
    FrameId id;
    if (taken_ids_ < free_ids_->size()) {
      id = (*free_ids_)[free_ids_->size() - 1 - taken_ids_];
      ++taken_ids_;
    } else {
      id = nodes_.Grow();
    }
    FrameNode& n = MutableNode(id);
    n = FrameNode();
    n.parent = parent;
    n.depth = parent == kNoFrame ? 0 : nodes_.Get(parent).depth + 1;
    n.alive = true;
    n.kind = kind;
    n.modified_revision = revision_;
    n.last_arrival_ns = commit_time_;
    n.info = std::move(info);
    if (parent != kNoFrame) ++MutableNode(parent).child_count;
    MutableNames().Set(name, id);
    ++frame_count_;
    return id;
  }

  // Every descendant of `root` (not `root` itself). O(frames).
  std::vector<FrameId> Descendants(FrameId root) const {
    std::vector<FrameId> out;
    // 0 unknown, 1 under root, 2 not under root.
    std::vector<uint8_t> state(static_cast<std::size_t>(nodes_.size()), 0);
    state[root] = 1;
    std::vector<FrameId> chain;
    for (FrameId i = 0; i < nodes_.size(); ++i) {
      if (!nodes_.Get(i).alive || state[i] != 0) continue;
      chain.clear();
      FrameId a = i;
      while (a != kNoFrame && state[a] == 0) {
        chain.push_back(a);
        a = nodes_.Get(a).parent;
      }
      const uint8_t s = a == kNoFrame ? 2 : state[a];
      for (FrameId c : chain) state[c] = s;
    }
    for (FrameId i = 0; i < nodes_.size(); ++i) {
      if (i != root && state[i] == 1 && nodes_.Get(i).alive) out.push_back(i);
    }
    return out;
  }

  void Remove(FrameId id) {
    const std::string name = NameOf(id);
    const FrameId parent = nodes_.Get(id).parent;
    const bool parent_alive = parent != kNoFrame && nodes_.Get(parent).alive;
    // The deletion's change names the frame's last parent (children go first in a subtree).
    std::string parent_name = parent_alive ? NameOf(parent) : std::string();
    MutableNode(id) = FrameNode();  // releases the history and the info
    if (parent_alive) --MutableNode(parent).child_count;
    MutableNames().Erase(name);
    freed_ids_.push_back(id);
    --frame_count_;
    Record(name, kNoFrame, ChangeKind::kDeleted, std::move(parent_name));
  }

  void DeleteSubtree(FrameId id) {
    if (nodes_.Get(id).child_count > 0) {
      std::vector<FrameId> below = Descendants(id);
      // Deepest first, so child counts stay consistent.
      std::sort(below.begin(), below.end(),
                [this](FrameId x, FrameId y) { return nodes_.Get(x).depth > nodes_.Get(y).depth; });
      for (FrameId d : below) Remove(d);
    }
    Remove(id);
  }

  // Inserts one sample into a dynamic edge (see docs/semantics.md, "History").
  absl::Status InsertSample(FrameNode& n, TimeNs stamp, const RigidTransform& X_PC,
                            const FieldName& field) {
    const HistoryLimits& limits = n.info->history;
    HistoryView& h = n.history;
    if (h.empty()) {
      h = HistoryView{SampleBuffer::Create(GrownCapacity(0, limits.max_samples), revision_), 0, 0};
      h.buffer->Append(stamp, X_PC, revision_, commit_time_);
      h.end = 1;
      return absl::OkStatus();
    }
    const TimeNs newest = h.newest();
    if (stamp > newest) {
      if (h.end == h.buffer->size() && h.end < h.buffer->capacity() &&
          h.buffer->CanTag(revision_)) {
        // Past every published view, tagged with this revision: in place.
        own_appends_.emplace_back(h.buffer, h.end);
        h.buffer->Append(stamp, X_PC, revision_, commit_time_);
        ++h.end;
      } else {
        Rebuild(h, limits, h.size(), &stamp, &X_PC, false);
      }
    } else {
      const TimeNs oldest_allowed = SaturatingSub(newest, limits.window_ns);
      if (stamp < oldest_allowed) {
        return absl::OutOfRangeError(
            absl::StrCat(field.str(), ": sample of frame '", n.info->name, "' at stamp ", stamp,
                         " ns is older than its history window: window_ns = ", limits.window_ns,
                         " behind the newest stamp ", newest, " ns, so stamps before ",
                         oldest_allowed, " ns are rejected"));
      }
      const TimeNs* stamps = h.buffer->stamps() + h.begin;
      const uint32_t pos =
          static_cast<uint32_t>(std::lower_bound(stamps, stamps + h.size(), stamp) - stamps);
      Rebuild(h, limits, pos, &stamp, &X_PC, stamps[pos] == stamp);
    }
    Trim(h, limits);
    return absl::OkStatus();
  }

  // Copies the view into a new buffer, inserting (or, with `replace`, overwriting) the sample
  // at position `pos`.
  void Rebuild(HistoryView& h, const HistoryLimits& limits, uint32_t pos, const TimeNs* stamp,
               const RigidTransform* X_PC, bool replace) {
    const uint32_t live = h.size() + (replace ? 0 : 1);
    auto buf = SampleBuffer::Create(GrownCapacity(live, limits.max_samples), revision_);
    const SampleBuffer& src = *h.buffer.get();
    buf->AppendCopies(src, h.begin, pos);
    buf->Append(*stamp, *X_PC, revision_, commit_time_);
    const uint32_t rest = pos + (replace ? 1 : 0);
    buf->AppendCopies(src, h.begin + rest, h.size() - rest);
    h = HistoryView{std::move(buf), 0, live};
  }

  static void Trim(HistoryView& h, const HistoryLimits& limits) {
    const TimeNs cutoff = SaturatingSub(h.newest(), limits.window_ns);
    while (h.size() > 1 && h.oldest() < cutoff) ++h.begin;
    while (h.size() > static_cast<uint32_t>(limits.max_samples)) ++h.begin;
  }

  absl::Status ApplyPut(PutFrame& op, const FieldName& field) {
    // A name found in the index is valid (only valid names get there); others are checked.
    FrameId id = Find(op.name);
    if (id == kNoFrame) FRAMETREE_RETURN_IF_ERROR(CheckName(op.name, field, ".name"));
    // The frame's current parent, when op.parent names it (no second lookup).
    FrameId same_parent = kNoFrame;
    if (!op.parent.empty()) {
      if (id != kNoFrame) {
        const FrameId p = nodes_.Get(id).parent;
        if (p != kNoFrame && NameOf(p) == op.parent) same_parent = p;
      }
      if (same_parent == kNoFrame) {
        FRAMETREE_RETURN_IF_ERROR(CheckName(op.parent, field, ".parent"));
      }
    }
    const auto where = [&] { return absl::StrCat(field.str(), " (frame '", op.name, "')"); };
    // A static put without a pose keeps the pose of a frame that was static (re-parented or
    // not); a new root, or a root made static, is the identity.
    const bool keep_pose = op.kind == FrameKind::kStatic && op.poses.empty() && id != kNoFrame &&
                           nodes_.Get(id).kind == FrameKind::kStatic;
    if (op.kind == FrameKind::kStatic) {
      if (op.poses.size() > 1) {
        return absl::InvalidArgumentError(absl::StrCat(
            where(), ": a static frame takes at most one pose in 'poses', got ", op.poses.size()));
      }
      if (op.poses.empty() && !keep_pose && !op.parent.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(field.str(), ".pose: frame '", op.name,
                         "' needs its pose X_parent_frame (a new static frame, or a dynamic "
                         "one made static)"));
      }
      if (op.ttl_ns.has_value() && *op.ttl_ns != 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(where(), ": ttl_ns applies to dynamic frames only"));
      }
      if (op.history.has_value()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where(), ": history limits apply to dynamic frames only"));
      }
    } else {
      if (op.ttl_ns.has_value() && *op.ttl_ns < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(where(), ": ttl_ns must be >= 0 (0 removes the TTL), got ", *op.ttl_ns));
      }
      if (op.history.has_value()) FRAMETREE_RETURN_IF_ERROR(ValidateLimits(*op.history, where()));
      for (PoseInput& p : op.poses) {
        if (!p.stamp_ns.has_value()) p.stamp_ns = commit_time_;  // recorded in the event
      }
    }
    FrameId parent = kNoFrame;
    if (!op.parent.empty()) {
      if (op.parent == op.name) {
        return absl::FailedPreconditionError(
            absl::StrCat(where(), ": a frame cannot be its own parent"));
      }
      parent = same_parent != kNoFrame ? same_parent : Find(op.parent);
      if (parent == kNoFrame) {
        return absl::NotFoundError(absl::StrCat(field.str(), ".parent: parent frame '", op.parent,
                                                "' of frame '", op.name, "' does not exist"));
      }
    }
    ChangeKind kind = ChangeKind::kUpdated;
    if (id == kNoFrame) {
      auto info = std::make_shared<FrameInfo>();
      info->name = op.name;
      info->authority = std::string(authority_);
      // A static frame keeps the tree's default limits too, for when it becomes dynamic.
      info->history = options_.default_history;
      if (op.kind == FrameKind::kDynamic) {
        info->history = op.history.value_or(options_.default_history);
        if (op.ttl_ns.has_value() && *op.ttl_ns > 0) info->ttl_ns = op.ttl_ns;
      }
      id = Create(op.name, parent, op.kind, std::move(info));
      kind = ChangeKind::kCreated;
    } else {
      const FrameNode& old = nodes_.Get(id);
      const bool reparent = old.parent != parent;
      const bool retype = old.kind != op.kind;
      if (reparent) {
        for (FrameId a = parent; a != kNoFrame; a = nodes_.Get(a).parent) {
          if (a == id) {
            return absl::FailedPreconditionError(absl::StrCat(
                where(), ": re-parenting under '", op.parent, "' would make a cycle: '", op.parent,
                "' is a descendant of '", op.name, "'"));
          }
        }
        const FrameId old_parent = old.parent;
        const int32_t old_depth = old.depth;
        const int32_t new_depth = parent == kNoFrame ? 0 : nodes_.Get(parent).depth + 1;
        if (old_parent != kNoFrame) --MutableNode(old_parent).child_count;
        if (parent != kNoFrame) ++MutableNode(parent).child_count;
        FrameNode& n = MutableNode(id);
        n.parent = parent;
        n.depth = new_depth;
        if (n.child_count > 0 && new_depth != old_depth) {
          for (FrameId d : Descendants(id)) MutableNode(d).depth += new_depth - old_depth;
        }
        kind = ChangeKind::kReparented;
      } else if (retype) {
        kind = ChangeKind::kRetyped;
      }
      FrameNode& n = MutableNode(id);
      if (reparent || retype) n.history = HistoryView();  // history is cleared
      n.kind = op.kind;
      // Frame settings.
      const FrameInfo& info = *n.info;
      std::optional<TimeNs> ttl = info.ttl_ns;
      HistoryLimits limits = info.history;
      if (op.kind == FrameKind::kStatic) {
        ttl.reset();
        limits = options_.default_history;
      } else {
        if (op.ttl_ns.has_value()) {
          ttl = *op.ttl_ns > 0 ? op.ttl_ns : std::nullopt;
        }
        if (op.history.has_value()) limits = *op.history;
      }
      if (ttl != info.ttl_ns || limits.window_ns != info.history.window_ns ||
          limits.max_samples != info.history.max_samples || info.authority != authority_) {
        auto copy = std::make_shared<FrameInfo>(info);
        copy->ttl_ns = ttl;
        copy->history = limits;
        copy->authority = std::string(authority_);
        n.info = std::move(copy);
        if (op.kind == FrameKind::kDynamic && !n.history.empty()) Trim(n.history, limits);
      }
      n.modified_revision = revision_;
    }
    FrameNode& n = MutableNode(id);
    if (op.kind == FrameKind::kStatic) {
      if (!op.poses.empty()) {
        n.set_static_X_PC(op.poses[0].X_PC);
      } else if (!keep_pose) {
        n.set_static_X_PC(RigidTransform::Identity());
      }
    } else {
      n.static_pose = tree_internal::SampleRef();  // (set if it was static)
      for (std::size_t i = 0; i < op.poses.size(); ++i) {
        FRAMETREE_RETURN_IF_ERROR(InsertSample(n, *op.poses[i].stamp_ns, op.poses[i].X_PC,
                                               FieldName{field.op, static_cast<int>(i)}));
      }
    }
    if (!op.poses.empty() || kind == ChangeKind::kCreated) n.last_arrival_ns = commit_time_;
    Record(op.name, id, kind);
    return absl::OkStatus();
  }

  absl::Status ApplyMove(MoveFrame& op, const FieldName& field) {
    FRAMETREE_RETURN_IF_ERROR(CheckName(op.name, field, ".name"));
    const FrameId id = Find(op.name);
    if (id == kNoFrame) {
      return absl::NotFoundError(
          absl::StrCat(field.str(), ".name: frame '", op.name, "' to move does not exist"));
    }
    FrameNode& n = MutableNode(id);
    const auto moved = [&](const RigidTransform& X_PC) {
      return op.side == MoveFrame::Side::kInParent ? op.delta * X_PC : X_PC * op.delta;
    };
    if (n.kind == FrameKind::kStatic) {
      n.set_static_X_PC(moved(n.static_X_PC()));
    } else {
      if (n.history.empty()) {
        return absl::FailedPreconditionError(
            absl::StrCat(field.str(), ": dynamic frame '", op.name, "' has no sample to move"));
      }
      if (!op.stamp_ns.has_value()) op.stamp_ns = commit_time_;
      const RigidTransform X_new = moved(n.history.pose(n.history.size() - 1));
      FRAMETREE_RETURN_IF_ERROR(InsertSample(n, *op.stamp_ns, X_new, field));
    }
    n.info = InfoWithAuthority(n.info);
    n.modified_revision = revision_;
    n.last_arrival_ns = commit_time_;
    Record(op.name, id, ChangeKind::kUpdated);
    return absl::OkStatus();
  }

  absl::Status ApplyDelete(const DeleteFrame& op, const FieldName& field) {
    FRAMETREE_RETURN_IF_ERROR(CheckName(op.name, field, ".name"));
    const FrameId id = Find(op.name);
    if (id == kNoFrame) {
      return absl::NotFoundError(
          absl::StrCat(field.str(), ".name: frame '", op.name, "' to delete does not exist"));
    }
    const FrameNode& n = nodes_.Get(id);
    if (n.child_count > 0 && !op.recursive) {
      std::string example;
      for (FrameId d : Descendants(id)) {
        if (nodes_.Get(d).parent == id) {
          example = NameOf(d);
          break;
        }
      }
      return absl::FailedPreconditionError(absl::StrCat(
          field.str(), ": frame '", op.name, "' has ", n.child_count, " child frame(s) (e.g. '",
          example, "'); set recursive to delete its subtree"));
    }
    DeleteSubtree(id);
    return absl::OkStatus();
  }

  const FrameTreeOptions& options_;
  AppendLog* append_log_;
  AppendLog own_appends_;  // in-place appends to buffers shared with the base
  std::vector<FrameId>* free_ids_;
  std::size_t taken_ids_ = 0;
  std::vector<FrameId> freed_ids_;
  PersistentTable<FrameNode>::Builder nodes_;
  std::shared_ptr<const NameIndex> names_;
  std::shared_ptr<NameIndex> owned_names_;
  int32_t frame_count_;
  int64_t revision_;
  TimeNs commit_time_;
  absl::string_view authority_;
  bool expiry_;
  std::vector<FrameChange> changes_;
  absl::InlinedVector<FrameId, 4> change_ids_;  // beside changes_
  absl::flat_hash_map<std::string, std::size_t> change_index_;
};

// ---------------------------------------------------------------------------------------------
// FrameTree: publication, retention, change feed.

FrameTree::FrameTree(FrameTreeOptions options) : options_(std::move(options)) {
  if (!options_.clock) {
    // The system clock (CLOCK_REALTIME, a vDSO call): cheaper per commit than
    // absl::GetCurrentTimeNanos, which interpolates a cycle counter.
    options_.clock = [] {
      return static_cast<TimeNs>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::system_clock::now().time_since_epoch())
                                     .count());
    };
  }
  if (options_.retained_revisions < 1) options_.retained_revisions = 1;
  auto empty = std::make_shared<Snapshot>(Snapshot::Key());
  empty->names_ = std::make_shared<const NameIndex>();
  std::lock_guard<std::mutex> lock(mu_);
  retained_.push_back(std::move(empty));
}

std::shared_ptr<const Snapshot> FrameTree::snapshot() const {
  std::lock_guard<std::mutex> lock(mu_);
  return retained_.back();
}

int64_t FrameTree::oldest_retained_revision() const {
  std::lock_guard<std::mutex> lock(mu_);
  return retained_.front()->revision();
}

int64_t FrameTree::retained_count() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(retained_.size());
}

absl::StatusOr<std::shared_ptr<const Snapshot>> FrameTree::SnapshotAt(int64_t revision) const {
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t current = retained_.back()->revision();
  const int64_t oldest = retained_.front()->revision();
  if (revision > current) {
    return absl::OutOfRangeError(absl::StrCat(
        "revision ", revision, " is not committed yet (the tree is at revision ", current, ")"));
  }
  if (revision < oldest) {
    return absl::OutOfRangeError(
        absl::StrCat("revision ", revision, " was compacted: only revisions ", oldest, " to ",
                     current, " are retained (the last ", options_.retained_revisions, ")"));
  }
  return retained_[RetainedIndexLocked(revision)];
}

std::size_t FrameTree::RetainedIndexLocked(int64_t revision) const {
  // Revisions are consecutive unless events were replayed at larger revisions (a replicated
  // store's numbering): then the snapshot in effect at `revision` is the last one <= it.
  const int64_t oldest = retained_.front()->revision();
  if (retained_.back()->revision() - oldest + 1 == static_cast<int64_t>(retained_.size())) {
    return static_cast<std::size_t>(revision - oldest);
  }
  auto it = std::upper_bound(
      retained_.begin(), retained_.end(), revision,
      [](int64_t r, const std::shared_ptr<const Snapshot>& s) { return r < s->revision(); });
  return static_cast<std::size_t>(it - retained_.begin()) - 1;
}

absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> FrameTree::ChangesSince(
    int64_t after_revision) const {
  if (after_revision < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("after_revision must be >= 0, got ", after_revision));
  }
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t current = retained_.back()->revision();
  const int64_t oldest = retained_.front()->revision();
  if (after_revision > current) {
    return absl::OutOfRangeError(absl::StrCat("revision ", after_revision,
                                              " is not committed yet (the tree is at revision ",
                                              current, ")"));
  }
  // The event of revision r lives in snapshot r; a restored tree's first snapshot has none.
  const bool oldest_has_event = retained_.front()->event() != nullptr;
  const int64_t first_event = oldest_has_event ? oldest : oldest + 1;
  if (after_revision + 1 < first_event) {
    return absl::OutOfRangeError(absl::StrCat("changes after revision ", after_revision,
                                              " were compacted: the change feed holds "
                                              "revisions ",
                                              first_event, " to ", current, " (the last ",
                                              options_.retained_revisions, ")"));
  }
  std::vector<std::shared_ptr<const ChangeEvent>> out;
  if (after_revision == current) return out;
  for (std::size_t i = after_revision < oldest ? 0 : RetainedIndexLocked(after_revision) + 1;
       i < retained_.size(); ++i) {
    if (retained_[i]->event() != nullptr) out.push_back(retained_[i]->event());
  }
  return out;
}

int64_t FrameTree::AwaitRevisionAfter(int64_t after_revision, absl::Time deadline) const {
  std::unique_lock<std::mutex> lock(mu_);
  ++waiters_;
  published_.wait_until(lock, absl::ToChronoTime(deadline),
                        [&] { return retained_.back()->revision() > after_revision; });
  --waiters_;
  return retained_.back()->revision();
}

void FrameTree::Publish(std::shared_ptr<Snapshot> next) {
  // Destroyed (or kept for reuse) outside the lock: one per publication, more only when a
  // Reset left more than K.
  std::shared_ptr<const Snapshot> dropped;
  const int64_t revision = next->revision();
  bool waited_for;
  {
    std::lock_guard<std::mutex> lock(mu_);
    retained_.push_back(std::move(next));
    if (retained_.size() > static_cast<std::size_t>(options_.retained_revisions)) {
      dropped = std::move(retained_.front());
      retained_.pop_front();
    }
    published_revision_.store(revision, std::memory_order_release);
    // A waiter registers under mu_ before it checks the revision, so one that is not counted
    // here will see this revision before it waits.
    waited_for = waiters_ > 0;
  }
  if (waited_for) published_.notify_all();
  RecycleLocked(std::move(dropped));
  while (retained_.size() > static_cast<std::size_t>(options_.retained_revisions)) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      dropped = std::move(retained_.front());
      retained_.pop_front();
    }
    RecycleLocked(std::move(dropped));
  }
}

namespace {
// At most this many evicted snapshots (and events) are kept: one commit publishes one
// revision and evicts one, so a couple suffice; more would only hold memory.
constexpr std::size_t kMaxSpares = 2;
// A kept event's change list is kept (to be overwritten) only up to this many entries.
constexpr std::size_t kMaxKeptChanges = 256;
}  // namespace

namespace {
// Orders every access a former holder made to an object before the writer reuses it, once
// use_count() (a relaxed load) has read 1: libstdc++ drops a reference with an acq_rel
// read-modify-write, so an acquire fence after that load synchronizes with the last holder's
// release. ThreadSanitizer does not model fences: under it, the same edge is made by copying
// the pointer once (an acq_rel increment and decrement that read from that release).
template <typename T>
inline void AcquireSoleOwnership(const std::shared_ptr<T>& p) {
#if defined(FRAMETREE_TREE_PLANTED_RACE)
  // Test builds only (FRAMETREE_TSAN_PLANTED_RACE): the acquire left out, a race the
  // ThreadSanitizer suite must report.
  (void)p;
#elif FRAMETREE_TREE_TSAN
  { std::shared_ptr<T> acquire = p; }
#else
  (void)p;
  std::atomic_thread_fence(std::memory_order_acquire);
#endif
}
}  // namespace

void FrameTree::RecycleLocked(std::shared_ptr<const Snapshot> evicted) {
  // use_count() == 1: `evicted` is the only reference, and none can appear (the tree hands
  // out no weak_ptr, and every holder's copy is gone).
  if (evicted == nullptr || evicted.use_count() != 1 || spare_snapshots_.size() >= kMaxSpares) {
    return;
  }
  AcquireSoleOwnership(evicted);
  std::shared_ptr<Snapshot> snap = std::const_pointer_cast<Snapshot>(std::move(evicted));
  std::shared_ptr<const ChangeEvent> event = std::move(snap->event_);
  snap->event_ = nullptr;
  const uint64_t filled_by = snap->event_sample_serial_;
  snap->event_sample_serial_ = 0;
  // The node table and names are kept when they are the newest revision's (the common case
  // while commits take the fast path, which shares them): reusing the spare for the next such
  // commit then assigns the same pointers, with no reference counting. Otherwise they are
  // released now, so a spare never holds what the newest revision does not.
  const Snapshot& newest = *retained_.back();
  if (!snap->nodes_.SharesWith(newest.nodes_) || snap->names_ != newest.names_) {
    snap->nodes_ = tree_internal::PersistentTable<tree_internal::FrameNode>();
    snap->names_ = nullptr;
  }
  spare_snapshots_.push_back(std::move(snap));
  ++recycled_snapshots_;
  if (event == nullptr || event.use_count() != 1 || spare_events_.size() >= kMaxSpares) return;
  AcquireSoleOwnership(event);
  std::shared_ptr<ChangeEvent> e = std::const_pointer_cast<ChangeEvent>(std::move(event));
  // The batch is kept when it is one operation with at most one pose (what CommitSample
  // writes into, in place); a larger one is the caller's operations, freed now rather than
  // held by the spare.
  const bool small_batch =
      e->batch.ops.size() == 1 && (!std::holds_alternative<PutFrame>(e->batch.ops[0]) ||
                                   std::get<PutFrame>(e->batch.ops[0]).poses.size() <= 1);
  if (!small_batch) e->batch = WriteBatch();
  if (e->changes.size() > kMaxKeptChanges) std::vector<FrameChange>().swap(e->changes);
  spare_events_.emplace_back(std::move(e), filled_by);
  ++recycled_events_;
}

void FrameTree::ReleaseSpareTablesLocked() {
  for (std::shared_ptr<Snapshot>& s : spare_snapshots_) {
    s->nodes_ = tree_internal::PersistentTable<tree_internal::FrameNode>();
    s->names_ = nullptr;
  }
}

std::shared_ptr<ChangeEvent> FrameTree::NewEventLocked(uint64_t* filled_by) {
  if (spare_events_.empty()) {
    if (filled_by != nullptr) *filled_by = 0;
    return std::make_shared<ChangeEvent>();
  }
  std::shared_ptr<ChangeEvent> e = std::move(spare_events_.back().first);
  if (filled_by != nullptr) *filled_by = spare_events_.back().second;
  spare_events_.pop_back();
  return e;
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageLocked(
    WriteBatch&& batch, bool undoable, std::optional<TimeNs> clock_read) {
  // Kept alive by retained_ or staged_ (both change only under write_mu_).
  const Snapshot* base = staged_.empty() ? retained_.back().get() : staged_.back().get();
  if (batch.ops.empty()) return absl::InvalidArgumentError("ops: the batch has no operations");
  if (batch.expected_revision.has_value() && *batch.expected_revision != base->revision()) {
    return absl::AbortedError(absl::StrCat("expected_revision ", *batch.expected_revision,
                                           " does not match: the tree is at revision ",
                                           base->revision()));
  }
  const TimeNs now = clock_read.has_value() ? *clock_read : options_.clock();
  const int64_t revision = base->revision() + 1;
  std::shared_ptr<ChangeEvent> event = NewEventLocked();  // every field is set below
  AppendLog* log = undoable ? &staged_appends_ : nullptr;
  if (std::shared_ptr<Snapshot> fast = TreeWriter::FastAppend(
          *base, batch, revision, now, log, &event->changes, &id_cache_, &spare_snapshots_)) {
    event->revision = revision;
    event->commit_time_ns = now;
    event->source = EventSource::kBatch;
    if (event->authority != batch.authority) event->authority = batch.authority;  // (reused)
    event->batch = std::move(batch);
    fast->event_ = event;
    fast->event_sample_serial_ = 0;
    ++fast_path_revisions_;
    if (undoable && staged_.empty()) free_ids_before_staging_ = free_ids_;
    staged_.push_back(std::move(fast));
    return std::shared_ptr<const ChangeEvent>(std::move(event));
  }
  {
    TreeWriter writer(*base, options_, &free_ids_, revision, now, batch.authority, false, log);
    writer.ReserveChanges(batch.ops.size());  // (retained with the event: no growth slack)
    for (std::size_t i = 0; i < batch.ops.size(); ++i) {
      FRAMETREE_RETURN_IF_ERROR(writer.Apply(batch.ops[i], i));
    }
    event->revision = revision;
    event->commit_time_ns = now;
    event->source = EventSource::kBatch;
    event->authority = batch.authority;
    event->changes = writer.TakeChanges();
    event->batch = std::move(batch);
    if (staged_.empty()) free_ids_before_staging_ = free_ids_;
    staged_.push_back(writer.Finish(event));
    ReleaseSpareTablesLocked();  // the newest tables change
    return staged_.back()->event();
  }
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageExpiryLocked(TimeNs now_ns) {
  std::shared_ptr<const Snapshot> base = StagedBaseLocked();
  const int64_t revision = base->revision() + 1;
  TreeWriter writer(*base, options_, &free_ids_, revision, now_ns, options_.expiry_authority, true,
                    &staged_appends_);
  auto event = std::make_shared<ChangeEvent>();
  writer.Expire(now_ns, &event->batch.ops);
  if (writer.empty()) return std::shared_ptr<const ChangeEvent>();
  event->revision = revision;
  event->commit_time_ns = now_ns;
  event->source = EventSource::kExpiry;
  event->authority = options_.expiry_authority;
  event->batch.authority = options_.expiry_authority;
  event->changes = writer.TakeChanges();
  if (staged_.empty()) free_ids_before_staging_ = free_ids_;
  staged_.push_back(writer.Finish(event));
  ReleaseSpareTablesLocked();
  return staged_.back()->event();
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::Commit(WriteBatch batch) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Commit: revisions are staged; publish or discard them first");
  }
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event =
      StageLocked(std::move(batch), /*undoable=*/false);
  if (event.ok()) PublishStagedLocked();
  return event;
}

WriteBatch PreparedSample::ToBatch(const PoseInput& pose) const {
  WriteBatch batch;
  PutFrame put;
  put.name = frame_;
  put.parent = parent_;
  put.kind = FrameKind::kDynamic;
  put.poses.push_back(pose);
  batch.ops.push_back(std::move(put));
  batch.authority = authority_;
  return batch;
}

namespace {
// Assigns only when different: a reused string that already holds the value is left alone
// (comparing is cheaper than copying, and keeps its capacity either way).
inline void AssignIfDifferent(std::string& to, const std::string& from) {
  if (to != from) to.assign(from);
}
}  // namespace

uint64_t PreparedSample::NextSerial() {
  static std::atomic<uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

const FrameNode* FrameTree::SampleTargetLocked(const Snapshot& base,
                                               PreparedSample& prepared) const {
  // The cached check: the same settings objects on the frame and its parent (see
  // PreparedSample::info_).
  if (prepared.tree_ == this && prepared.id_ != kNoFrame && prepared.id_ < base.nodes_.size()) {
    const FrameNode& n = base.nodes_[prepared.id_];
    if (n.alive && n.info == prepared.info_ && n.parent == prepared.parent_id_ &&
        (n.parent == kNoFrame || base.nodes_[n.parent].info == prepared.parent_info_)) {
      return &n;
    }
  }
  // The full check, by name: an existing frame with that parent and that last authority.
  prepared.tree_ = this;
  prepared.id_ = kNoFrame;
  prepared.info_.reset();
  prepared.parent_info_.reset();
  const FrameId id = base.names_->Find(prepared.frame_);
  if (id == kNoFrame) return nullptr;
  const FrameNode& n = base.nodes_[id];
  if (n.parent == kNoFrame ? !prepared.parent_.empty() : base.Name(n.parent) != prepared.parent_) {
    return nullptr;
  }
  if (n.info->authority != prepared.authority_) return nullptr;
  prepared.id_ = id;
  prepared.parent_id_ = n.parent;
  prepared.info_ = n.info;
  if (n.parent != kNoFrame) prepared.parent_info_ = base.nodes_[n.parent].info;
  return &n;
}

absl::StatusOr<int64_t> FrameTree::CommitSample(PreparedSample& prepared, const PoseInput& pose) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "CommitSample: revisions are staged; publish or discard them first");
  }
  const Snapshot& base = *retained_.back();  // (changes only under write_mu_)
  const TimeNs now = options_.clock();
  const int64_t revision = base.revision() + 1;
  const TimeNs stamp = pose.stamp_ns.value_or(now);
  // The conditions of TreeWriter::FastAppend for this one operation: an existing dynamic frame
  // with the same parent and the frame's last authority, a stamp newer than its newest, room
  // in its buffer. (No TTL or history change: the batch sets neither.)
  SampleBuffer* buffer = nullptr;
  if (const FrameNode* n = SampleTargetLocked(base, prepared);
      n != nullptr && n->kind == FrameKind::kDynamic) {
    SampleBuffer* b = n->history.buffer.get();
    if (b != nullptr && b->CanTag(revision)) {
      const uint32_t size = b->size();  // the writer sees every slot
      if (size > 0 && size < b->capacity() && stamp > b->stamps()[size - 1]) buffer = b;
    }
  }
  if (buffer == nullptr) {
    // Everything else, as the batch it stands for.
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> event =
        StageLocked(prepared.ToBatch(pose), /*undoable=*/false, now);
    if (!event.ok()) return event.status();
    PublishStagedLocked();
    return revision;
  }
  // Nothing below can fail.
  buffer->Append(stamp, pose.X_PC, revision, now);
  uint64_t filled_by = 0;
  std::shared_ptr<ChangeEvent> event = NewEventLocked(&filled_by);  // every field is set below
  event->revision = revision;
  event->commit_time_ns = now;
  event->source = EventSource::kBatch;
  WriteBatch& batch = event->batch;
  if (filled_by != prepared.serial_) {
    // The batch as applied, in the reused event's storage when it has the same shape.
    AssignIfDifferent(event->authority, prepared.authority_);
    batch.expected_revision.reset();
    AssignIfDifferent(batch.authority, prepared.authority_);
    PutFrame* put = batch.ops.size() == 1 ? std::get_if<PutFrame>(&batch.ops[0]) : nullptr;
    if (put == nullptr) {
      batch.ops.clear();
      put = &std::get<PutFrame>(batch.ops.emplace_back(std::in_place_type<PutFrame>));
    }
    AssignIfDifferent(put->name, prepared.frame_);
    AssignIfDifferent(put->parent, prepared.parent_);
    put->kind = FrameKind::kDynamic;
    put->ttl_ns.reset();
    put->history.reset();
    if (put->poses.size() != 1) put->poses.resize(1);
    if (event->changes.size() != 1) event->changes.resize(1);
    FrameChange& change = event->changes[0];
    AssignIfDifferent(change.frame, prepared.frame_);
    change.kind = ChangeKind::kUpdated;
    AssignIfDifferent(change.parent, prepared.parent_);
  }
  // (Else this PreparedSample filled the event last: every field but these is as it left it.)
  PoseInput& recorded = std::get<PutFrame>(batch.ops[0]).poses[0];
  recorded.stamp_ns = stamp;
  recorded.X_PC = pose.X_PC;
  // A snapshot sharing every node and name with the base.
  std::shared_ptr<Snapshot> snap =
      TreeWriter::SharingSnapshot(base, revision, now, &spare_snapshots_);
  snap->event_ = std::move(event);
  snap->event_sample_serial_ = prepared.serial_;
  ++fast_path_revisions_;
  Publish(std::move(snap));
  return revision;
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::ExpireStale(TimeNs now_ns) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "ExpireStale: revisions are staged; publish or discard them first");
  }
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = StageExpiryLocked(now_ns);
  if (event.ok() && *event != nullptr) PublishStagedLocked();
  return event;
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::Stage(WriteBatch batch) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StageLocked(std::move(batch), /*undoable=*/true);
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageExpiry(TimeNs now_ns) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StageExpiryLocked(now_ns);
}

std::shared_ptr<const Snapshot> FrameTree::StagedBaseLocked() const {
  if (!staged_.empty()) return staged_.back();
  // retained_ changes only under write_mu_, which the caller holds, so it can be read without
  // mu_ (readers only copy from it).
  return retained_.back();
}

std::shared_ptr<const Snapshot> FrameTree::staged_snapshot() const {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StagedBaseLocked();
}

void FrameTree::PublishStagedLocked() {
  free_ids_before_staging_.clear();
  staged_appends_.clear();
  for (std::shared_ptr<Snapshot>& next : staged_) Publish(std::move(next));
  staged_.clear();  // keeps its capacity: the next commit does not allocate it again
}

void FrameTree::PublishStaged() {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  PublishStagedLocked();
}

void FrameTree::DiscardStaged() {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (staged_.empty()) return;
  // Forget the samples the staged revisions appended to shared buffers, newest first: their
  // revision numbers will be used again by the next commits.
  for (auto it = staged_appends_.rbegin(); it != staged_appends_.rend(); ++it) {
    it->first->Truncate(it->second);
  }
  staged_appends_.clear();
  staged_.clear();
  free_ids_ = std::move(free_ids_before_staging_);
  free_ids_before_staging_.clear();
}

absl::Status FrameTree::Replay(const ChangeEvent& recorded, bool allow_gap) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Replay: revisions are staged; publish or discard them first");
  }
  std::shared_ptr<const Snapshot> base = snapshot();
  if (recorded.revision <= base->revision() ||
      (!allow_gap && recorded.revision != base->revision() + 1)) {
    return absl::FailedPreconditionError(absl::StrCat("cannot replay revision ", recorded.revision,
                                                      ": the tree is at ", base->revision()));
  }
  auto event = std::make_shared<ChangeEvent>(recorded);
  event->batch.expected_revision.reset();
  const bool expiry = recorded.source == EventSource::kExpiry;
  TreeWriter writer(*base, options_, &free_ids_, recorded.revision, recorded.commit_time_ns,
                    recorded.authority, expiry);
  writer.ReserveChanges(event->batch.ops.size());
  for (std::size_t i = 0; i < event->batch.ops.size(); ++i) {
    FRAMETREE_RETURN_IF_ERROR(writer.Apply(event->batch.ops[i], i));
  }
  event->changes = writer.TakeChanges();
  Publish(writer.Finish(event));
  ReleaseSpareTablesLocked();
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<FrameTree>> FrameTree::Restore(
    FrameTreeOptions options, int64_t revision, TimeNs commit_time_ns,
    const std::vector<FrameRecord>& frames) {
  if (revision < 0) {
    return absl::InvalidArgumentError(absl::StrCat("revision must be >= 0, got ", revision));
  }
  auto tree = std::make_unique<FrameTree>(std::move(options));
  std::lock_guard<std::mutex> write_lock(tree->write_mu_);
  std::shared_ptr<const Snapshot> base = tree->snapshot();
  TreeWriter writer(*base, tree->options_, &tree->free_ids_, revision, commit_time_ns, "", false);
  // Parents first: repeatedly restore records whose parent exists.
  absl::flat_hash_set<std::string> names;
  for (const FrameRecord& r : frames) names.insert(r.name);
  std::vector<const FrameRecord*> pending;
  for (const FrameRecord& r : frames) pending.push_back(&r);
  absl::flat_hash_set<std::string> done;
  while (!pending.empty()) {
    std::vector<const FrameRecord*> next;
    for (const FrameRecord* r : pending) {
      if (!r->parent.empty() && !done.contains(r->parent)) {
        if (!names.contains(r->parent)) {
          return absl::NotFoundError(absl::StrCat("parent '", r->parent, "' of frame '", r->name,
                                                  "' is not among the records"));
        }
        next.push_back(r);
        continue;
      }
      FRAMETREE_RETURN_IF_ERROR(writer.Restore(*r));
      done.insert(r->name);
    }
    if (next.size() == pending.size()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the records' parents form a cycle (e.g. frame '", next[0]->name, "')"));
    }
    pending = std::move(next);
  }
  writer.TakeChanges();
  std::shared_ptr<Snapshot> snap = writer.Finish(nullptr);
  {
    std::lock_guard<std::mutex> lock(tree->mu_);
    tree->retained_.clear();
    tree->retained_.push_back(snap);
    tree->published_revision_.store(revision, std::memory_order_release);
  }
  return tree;
}

absl::Status FrameTree::Reset(int64_t revision, TimeNs commit_time_ns,
                              const std::vector<FrameRecord>& frames) {
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<FrameTree> fresh,
                             Restore(options_, revision, commit_time_ns, frames));
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Reset: revisions are staged; publish or discard them first");
  }
  free_ids_ = std::move(fresh->free_ids_);
  ReleaseSpareTablesLocked();
  {
    std::lock_guard<std::mutex> lock(mu_);
    retained_ = std::move(fresh->retained_);
    published_revision_.store(revision, std::memory_order_release);
  }
  published_.notify_all();
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------

PairSignature PairSignature::At(const Snapshot& snapshot, absl::string_view target,
                                absl::string_view source) {
  PairSignature signature;
  absl::StatusOr<std::vector<FrameId>> edges = snapshot.PathEdges(target, source);
  signature.code_ = edges.status().code();
  if (edges.ok()) {
    signature.edges_.reserve(edges->size() + 2);
    for (FrameId e : *edges) signature.edges_.emplace_back(e, snapshot.ModifiedRevision(e));
    // The endpoints themselves (an empty path still depends on them existing).
    signature.edges_.emplace_back(snapshot.Find(target), -1);
    signature.edges_.emplace_back(snapshot.Find(source), -2);
  }
  return signature;
}

bool PairWatch::Changed(const Snapshot& snapshot) {
  PairSignature signature = PairSignature::At(snapshot, target_, source_);
  const bool changed = !last_.has_value() || signature != *last_;
  last_ = std::move(signature);
  return changed;
}

}  // namespace frametree
