#include "store/etcd_values.h"

#include <utility>
#include <variant>

#include "absl/strings/str_cat.h"
#include "store/byte_io.h"
#include "store/frame_record_codec.h"

namespace frametree::store {
namespace {

constexpr uint8_t kGuardFormat = 1;
constexpr uint8_t kFrameFormat = 2;  // = the record layout it holds
constexpr uint8_t kChunkFormat = 1;  // staged chunks, commit markers, folded records

void Str(ByteWriter& w, absl::string_view s) {
  w.I64(static_cast<int64_t>(s.size()));
  w.Bytes(s);
}
void OptI64(ByteWriter& w, const std::optional<int64_t>& v) {
  w.U8(v.has_value() ? 1 : 0);
  if (v) w.I64(*v);
}
void Pose(ByteWriter& w, const RigidTransform& X) {
  const DualQuaternion& q = X.dual_quaternion();
  for (double d : {q.real().w(), q.real().x(), q.real().y(), q.real().z(), q.dual().w(),
                   q.dual().x(), q.dual().y(), q.dual().z()}) {
    w.F64(d);
  }
}

// Reads a guard value; a failed read makes every later one fail too (ok() then false).
class Reader {
 public:
  explicit Reader(const std::string& in) : in_(in) {}
  bool ok() const { return ok_; }
  bool done() const { return in_.remaining() == 0; }
  uint8_t U8() {
    uint8_t v = 0;
    ok_ = ok_ && in_.U8(&v);
    return v;
  }
  int64_t I64() {
    int64_t v = 0;
    ok_ = ok_ && in_.I64(&v);
    return v;
  }
  std::string Str() {
    std::string s;
    const int64_t n = I64();
    ok_ = ok_ && n >= 0 && in_.Bytes(static_cast<size_t>(n), &s);
    return s;
  }
  std::optional<int64_t> OptI64() {
    if (U8() == 0) return std::nullopt;
    return I64();
  }
  RigidTransform Pose() {
    double d[8] = {};
    for (double& v : d) ok_ = ok_ && in_.F64(&v);
    absl::StatusOr<RigidTransform> X = RigidTransform::FromStoredDualQuaternion(
        DualQuaternion(Quaternion(d[0], d[1], d[2], d[3]), Quaternion(d[4], d[5], d[6], d[7])));
    if (!ok_ || !X.ok()) {
      ok_ = false;
      return RigidTransform::Identity();
    }
    return *X;
  }

 private:
  ByteReader in_;
  bool ok_ = true;
};

void WriteOp(ByteWriter& w, const FrameOp& op) {
  if (const auto* put = std::get_if<PutFrame>(&op)) {
    w.U8(0);
    Str(w, put->name);
    Str(w, put->parent);
    w.U8(static_cast<uint8_t>(put->kind));
    w.I64(static_cast<int64_t>(put->poses.size()));
    for (const PoseInput& p : put->poses) {
      OptI64(w, p.stamp_ns);
      Pose(w, p.X_PC);
    }
    OptI64(w, put->ttl_ns);
    w.U8(put->history.has_value() ? 1 : 0);
    if (put->history) {
      w.I64(put->history->window_ns);
      w.I64(put->history->max_samples);
    }
  } else if (const auto* move = std::get_if<MoveFrame>(&op)) {
    w.U8(1);
    Str(w, move->name);
    Pose(w, move->delta);
    w.U8(static_cast<uint8_t>(move->side));
    OptI64(w, move->stamp_ns);
  } else {
    const auto& del = std::get<DeleteFrame>(op);
    w.U8(2);
    Str(w, del.name);
    w.U8(del.recursive ? 1 : 0);
  }
}

bool ReadOp(Reader& r, FrameOp* op) {
  switch (r.U8()) {
    case 0: {
      PutFrame put;
      put.name = r.Str();
      put.parent = r.Str();
      put.kind = r.U8() == 0 ? FrameKind::kStatic : FrameKind::kDynamic;
      const int64_t n = r.I64();
      if (n < 0 || n > (int64_t{1} << 28)) return false;
      for (int64_t i = 0; i < n && r.ok(); ++i) {
        PoseInput p;
        p.stamp_ns = r.OptI64();
        p.X_PC = r.Pose();
        put.poses.push_back(p);
      }
      put.ttl_ns = r.OptI64();
      if (r.U8() != 0) {
        HistoryLimits h;
        h.window_ns = r.I64();
        h.max_samples = static_cast<int32_t>(r.I64());
        put.history = h;
      }
      *op = std::move(put);
      return r.ok();
    }
    case 1: {
      MoveFrame move;
      move.name = r.Str();
      move.delta = r.Pose();
      move.side = r.U8() == 0 ? MoveFrame::Side::kInParent : MoveFrame::Side::kInFrame;
      move.stamp_ns = r.OptI64();
      *op = std::move(move);
      return r.ok();
    }
    case 2: {
      DeleteFrame del;
      del.name = r.Str();
      del.recursive = r.U8() != 0;
      *op = std::move(del);
      return r.ok();
    }
    default:
      return false;
  }
}

void EventHeader(ByteWriter& w, uint8_t tag, const ChangeEvent& event,
                 const std::string& write_id) {
  w.U8(tag);
  w.U8(kGuardFormat);
  Str(w, write_id);
  w.I64(event.commit_time_ns);
  w.U8(static_cast<uint8_t>(event.source));
  Str(w, event.authority);
  Str(w, event.batch.authority);
}

}  // namespace

std::string EncodeBatchValue(const ChangeEvent& event, const std::string& write_id) {
  ByteWriter w;
  EventHeader(w, 'B', event, write_id);
  w.I64(static_cast<int64_t>(event.batch.ops.size()));
  for (const FrameOp& op : event.batch.ops) WriteOp(w, op);
  return w.Take();
}

std::string EncodePointerValue(const ChangeEvent& event, const std::string& write_id,
                               const std::string& batch_id, int64_t op_chunks, int64_t op_count) {
  ByteWriter w;
  EventHeader(w, 'P', event, write_id);
  Str(w, batch_id);
  w.I64(op_chunks);
  w.I64(op_count);
  return w.Take();
}

std::string EncodeFenceValue(const std::string& write_id, int64_t tree_revision,
                             TimeNs commit_time_ns) {
  ByteWriter w;
  w.U8('F');
  w.U8(kGuardFormat);
  Str(w, write_id);
  w.I64(tree_revision);
  w.I64(commit_time_ns);
  return w.Take();
}

absl::StatusOr<GuardValue> DecodeGuardValue(const std::string& bytes) {
  Reader r(bytes);
  GuardValue g;
  const uint8_t tag = r.U8();
  const uint8_t version = r.U8();
  if (!r.ok() || (tag != 'B' && tag != 'F' && tag != 'P') || version != kGuardFormat) {
    return absl::DataLossError(
        "etcd store: the guard key does not hold a frametree batch of format version 1 (another "
        "application's key, or a newer frametree?)");
  }
  g.fence = tag == 'F';
  g.write_id = r.Str();
  if (g.fence) {
    g.fence_tree_revision = r.I64();
    g.fence_commit_time_ns = r.I64();
  } else {
    g.event.commit_time_ns = r.I64();
    g.event.source = r.U8() == 0 ? EventSource::kBatch : EventSource::kExpiry;
    g.event.authority = r.Str();
    g.event.batch.authority = r.Str();
  }
  if (tag == 'P') {
    g.pointer = true;
    g.batch_id = r.Str();
    g.op_chunks = r.I64();
    g.op_count = r.I64();
    if (g.op_chunks < 0 || g.op_count < 0)
      return absl::DataLossError("etcd store: bad chunk count");
  } else if (tag == 'B') {
    const int64_t n = r.I64();
    if (n < 0 || n > (int64_t{1} << 28)) return absl::DataLossError("etcd store: bad op count");
    for (int64_t i = 0; i < n && r.ok(); ++i) {
      FrameOp op;
      if (!ReadOp(r, &op)) break;
      g.event.batch.ops.push_back(std::move(op));
    }
  }
  if (!r.ok() || !r.done()) return absl::DataLossError("etcd store: a truncated guard value");
  return g;
}

std::string EncodeFrameValue(const FrameRecord& record, const std::optional<Sample>& newest) {
  ByteWriter w(160);
  w.U8('R');
  w.U8(kFrameFormat);
  EncodeFrameRecord(record, newest, w);
  return w.Take();
}

absl::StatusOr<FrameRecord> DecodeFrameValue(const std::string& name, const std::string& bytes) {
  ByteReader in(bytes);
  uint8_t tag = 0, version = 0;
  if (!in.U8(&tag) || !in.U8(&version) || tag != 'R' || (version != 1 && version != 2)) {
    return absl::DataLossError(
        absl::StrCat("etcd store: the key of frame '", name, "' is not a frametree record"));
  }
  absl::StatusOr<FrameRecord> record =
      DecodeFrameRecord(in, version, name, absl::StrCat("the record of frame '", name, "'"));
  if (record.ok() && in.remaining() != 0) {
    record = absl::DataLossError(absl::StrCat("the record of frame '", name, "' has ",
                                              in.remaining(), " bytes after its end"));
  }
  if (!record.ok()) {
    return absl::DataLossError(
        absl::StrCat("etcd store: the record of frame '", name,
                     "' is truncated or corrupt: ", record.status().message()));
  }
  return record;
}

std::string EncodeFoldedFrameValue(int64_t modified_revision, const std::string& record_value) {
  ByteWriter w(record_value.size() + 10);
  w.U8('W');
  w.U8(kChunkFormat);
  w.I64(modified_revision);
  w.Bytes(record_value);
  return w.Take();
}

absl::StatusOr<FrameRecord> DecodeFrameKeyValue(const std::string& name, const std::string& bytes,
                                                int64_t key_mod_revision) {
  if (bytes.size() < 10 || bytes[0] != 'W') {
    absl::StatusOr<FrameRecord> r = DecodeFrameValue(name, bytes);
    if (r.ok()) r->modified_revision = key_mod_revision;
    return r;
  }
  ByteReader in(bytes);
  uint8_t tag = 0, version = 0;
  int64_t revision = 0;
  if (!in.U8(&tag) || !in.U8(&version) || version != kChunkFormat || !in.I64(&revision)) {
    return absl::DataLossError(
        absl::StrCat("etcd store: the key of frame '", name, "' is not a frametree record"));
  }
  absl::StatusOr<FrameRecord> r = DecodeFrameValue(name, bytes.substr(10));
  if (r.ok()) r->modified_revision = revision;
  return r;
}

size_t EncodedOpSize(const FrameOp& op) {
  ByteWriter w;
  WriteOp(w, op);
  return w.Take().size();
}

std::string EncodeOpChunk(const std::vector<FrameOp>& ops) {
  ByteWriter w;
  w.U8('O');
  w.U8(kChunkFormat);
  w.I64(static_cast<int64_t>(ops.size()));
  for (const FrameOp& op : ops) WriteOp(w, op);
  return w.Take();
}

absl::Status DecodeOpChunk(const std::string& bytes, std::vector<FrameOp>* out) {
  Reader r(bytes);
  if (r.U8() != 'O' || r.U8() != kChunkFormat || !r.ok()) {
    return absl::DataLossError("etcd store: a staged op chunk of an unknown format");
  }
  const int64_t n = r.I64();
  if (!r.ok() || n < 0 || n > (int64_t{1} << 28)) {
    return absl::DataLossError("etcd store: bad op count in a staged chunk");
  }
  for (int64_t i = 0; i < n; ++i) {
    FrameOp op;
    if (!ReadOp(r, &op)) return absl::DataLossError("etcd store: a truncated staged op chunk");
    out->push_back(std::move(op));
  }
  if (!r.done()) return absl::DataLossError("etcd store: bytes after a staged op chunk");
  return absl::OkStatus();
}

std::string EncodeRecordChunk(const std::vector<StagedRecord>& records) {
  ByteWriter w;
  w.U8('C');
  w.U8(kChunkFormat);
  w.I64(static_cast<int64_t>(records.size()));
  for (const StagedRecord& rec : records) {
    Str(w, rec.name);
    w.U8(rec.value.has_value() ? 1 : 0);
    Str(w, rec.value.value_or(""));
  }
  return w.Take();
}

absl::Status DecodeRecordChunk(const std::string& bytes, std::vector<StagedRecord>* out) {
  Reader r(bytes);
  if (r.U8() != 'C' || r.U8() != kChunkFormat || !r.ok()) {
    return absl::DataLossError("etcd store: a staged record chunk of an unknown format");
  }
  const int64_t n = r.I64();
  if (!r.ok() || n < 0 || n > (int64_t{1} << 28)) {
    return absl::DataLossError("etcd store: bad record count in a staged chunk");
  }
  for (int64_t i = 0; i < n && r.ok(); ++i) {
    StagedRecord rec;
    rec.name = r.Str();
    const bool present = r.U8() != 0;
    std::string value = r.Str();
    if (present) rec.value = std::move(value);
    out->push_back(std::move(rec));
  }
  if (!r.ok() || !r.done()) return absl::DataLossError("etcd store: a truncated record chunk");
  return absl::OkStatus();
}

std::string EncodeCommitMarker(const CommitMarker& marker) {
  ByteWriter w;
  w.U8('M');
  w.U8(kChunkFormat);
  Str(w, marker.batch_id);
  w.I64(marker.record_chunks);
  return w.Take();
}

absl::StatusOr<CommitMarker> DecodeCommitMarker(const std::string& bytes) {
  Reader r(bytes);
  CommitMarker m;
  const uint8_t tag = r.U8();
  const uint8_t version = r.U8();
  m.batch_id = r.Str();
  m.record_chunks = r.I64();
  if (!r.ok() || !r.done() || tag != 'M' || version != kChunkFormat || m.record_chunks < 0) {
    return absl::DataLossError("etcd store: a commit marker of an unknown format");
  }
  return m;
}

}  // namespace frametree::store
