// TreeWriter: the general write of a batch, one operation at a time, and restore.
#include "internal/tree_writer.h"

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/history.h"
#include "internal/retained_bytes.h"

namespace frametree {

using tree_internal::SaturatingSub;
using tree_internal::TrimmedBegin;

namespace {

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

}  // namespace

absl::Status RefuseOp(absl::StatusCode code, const FieldName& field, ErrorDetail::Field part,
                      ErrorDetail detail, ErrorDetail* out) {
  static constexpr absl::string_view kParts[] = {"", ".name", ".parent", ".pose"};
  std::string message = absl::StrCat("ops[", field.op, "]");
  if (field.pose >= 0) absl::StrAppend(&message, ".poses[", field.pose, "]");
  absl::StrAppend(&message, kParts[static_cast<int>(part)], detail.Reason(true));
  if (out != nullptr) {
    detail.op = field.op;
    if (field.pose >= 0) detail.pose = static_cast<std::size_t>(field.pose);
    detail.field = part;
    *out = std::move(detail);
  }
  return absl::Status(code, message);
}

absl::Status CheckName(absl::string_view name, const FieldName& field, ErrorDetail::Field part,
                       absl::string_view frame, ErrorDetail* out) {
  // ValidateFrameName(name, f) reads f + ValidateFrameName(name, "").
  const absl::Status problem = ValidateFrameName(name, "");
  if (problem.ok()) return problem;
  ErrorDetail detail;
  detail.frame = std::string(frame);
  detail.reason = std::string(problem.message());
  return RefuseOp(problem.code(), field, part, std::move(detail), out);
}

absl::Status TreeWriter::Refuse(absl::StatusCode code, const FieldName& field,
                                ErrorDetail::Field part, absl::string_view frame,
                                std::string reason) const {
  ErrorDetail detail;
  detail.frame = std::string(frame);
  detail.reason = std::move(reason);
  return RefuseOp(code, field, part, std::move(detail), detail_);
}

// Restore: creates a frame from a record (parents first).
absl::StatusOr<FrameId> TreeWriter::Restore(const FrameRecord& r, FrameId parent) {
  FRAMETREE_RETURN_IF_ERROR(ValidateFrameName(r.name, "frames[].name"));
  auto info = std::make_shared<FrameInfo>();
  info->name = r.name;
  info->authority = r.authority;
  info->ttl_ns = r.ttl_ns;
  info->history = r.history;
  if (std::string problem = LimitsProblem(info->history); !problem.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(r.name, ": ", problem));
  }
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
  return id;
}

std::vector<FrameChange> TreeWriter::TakeChanges() {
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

// A writer abandoned on an error undoes its in-place appends: their slots carry the
// revision number the next commit will use.
TreeWriter::~TreeWriter() {
  for (auto it = own_appends_.rbegin(); it != own_appends_.rend(); ++it) {
    it->first->Truncate(it->second);
  }
}

std::shared_ptr<Snapshot> TreeWriter::Finish(std::shared_ptr<const ChangeEvent> event) {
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
  auto snap = std::make_shared<tree_internal::SnapshotData>();
  snap->revision_ = revision_;
  snap->commit_time_ns_ = commit_time_;
  snap->frame_count_ = frame_count_;
  std::size_t ttl_replaced = 0;
  tree_internal::Data(*snap).ttl_frames = TtlFramesAfter(&ttl_replaced);
  snap->replaced_bytes = nodes_.ReplacedBytes(tree_internal::ReplacedNodeBytes) + ttl_replaced;
  if (owned_names_) snap->replaced_bytes += names_->ReplacedBytes(*owned_names_);
  tree_internal::Data(*snap).nodes = std::move(nodes_).Build();
  tree_internal::Data(*snap).names =
      owned_names_ ? std::shared_ptr<const NameIndex>(std::move(owned_names_)) : std::move(names_);
  snap->event_ = std::move(event);
  // Ids freed by this write become reusable; the ones taken are removed.
  free_ids_->resize(free_ids_->size() - taken_ids_);
  free_ids_->insert(free_ids_->end(), freed_ids_.begin(), freed_ids_.end());
  return snap;
}

std::shared_ptr<const tree_internal::TtlSet> TreeWriter::TtlFramesAfter(
    std::size_t* replaced_bytes) const {
  std::vector<FrameId> gained, lost;
  nodes_.ForEachOwnedWithBase([&](FrameId id, const FrameNode* old, const FrameNode& now) {
    const bool had = old != nullptr && old->has_ttl();
    const bool has = now.has_ttl();
    if (had && !has) lost.push_back(id);
    if (has && !had) gained.push_back(id);
  });
  // (Chunks are visited in the order they were copied: sort.)
  std::sort(gained.begin(), gained.end());
  std::sort(lost.begin(), lost.end());
  return tree_internal::TtlSet::With(ttl_frames_, gained, lost, replaced_bytes);
}

void TreeWriter::Record(const std::string& frame, FrameId id, ChangeKind kind,
                        std::string last_parent) {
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

std::shared_ptr<const FrameInfo> TreeWriter::InfoWithAuthority(
    const std::shared_ptr<const FrameInfo>& info) {
  if (info->authority == authority_) return info;
  auto copy = std::make_shared<FrameInfo>(*info);
  copy->authority = std::string(authority_);
  return copy;
}

std::string TreeWriter::LimitsProblem(const HistoryLimits& h) {
  if (h.window_ns <= 0) return absl::StrCat("history.window_ns must be > 0, got ", h.window_ns);
  if (h.max_samples < 1) {
    return absl::StrCat("history.max_samples must be >= 1, got ", h.max_samples);
  }
  return std::string();
}

FrameId TreeWriter::Create(const std::string& name, FrameId parent, FrameKind kind,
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

std::vector<FrameId> TreeWriter::Descendants(FrameId root) const {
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

void TreeWriter::Remove(FrameId id) {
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

void TreeWriter::DeleteSubtree(FrameId id) {
  if (nodes_.Get(id).child_count > 0) {
    std::vector<FrameId> below = Descendants(id);
    // Deepest first, so child counts stay consistent.
    std::sort(below.begin(), below.end(),
              [this](FrameId x, FrameId y) { return nodes_.Get(x).depth > nodes_.Get(y).depth; });
    for (FrameId d : below) Remove(d);
  }
  Remove(id);
}

absl::Status TreeWriter::InsertSample(FrameNode& n, TimeNs stamp, const RigidTransform& X_PC,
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
    if (h.end == h.buffer->size() && h.end < h.buffer->capacity() && h.buffer->CanTag(revision_)) {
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
      return Refuse(absl::StatusCode::kOutOfRange, field, ErrorDetail::Field::kNone, n.info->name,
                    absl::StrCat(": sample of frame '", n.info->name, "' at stamp ", stamp,
                                 " ns is older than its history window: window_ns = ",
                                 limits.window_ns, " behind the newest stamp ", newest,
                                 " ns, so stamps before ", oldest_allowed, " ns are rejected"));
    }
    const TimeNs* stamps = h.buffer->stamps() + h.begin;
    const uint32_t pos =
        static_cast<uint32_t>(std::lower_bound(stamps, stamps + h.size(), stamp) - stamps);
    Rebuild(h, limits, pos, &stamp, &X_PC, stamps[pos] == stamp);
  }
  Trim(h, limits);
  return absl::OkStatus();
}

void TreeWriter::Rebuild(HistoryView& h, const HistoryLimits& limits, uint32_t pos,
                         const TimeNs* stamp, const RigidTransform* X_PC, bool replace) {
  const uint32_t live = h.size() + (replace ? 0 : 1);
  auto buf = SampleBuffer::Create(GrownCapacity(live, limits.max_samples), revision_);
  const SampleBuffer& src = *h.buffer.get();
  buf->AppendCopies(src, h.begin, pos);
  buf->Append(*stamp, *X_PC, revision_, commit_time_);
  const uint32_t rest = pos + (replace ? 1 : 0);
  buf->AppendCopies(src, h.begin + rest, h.size() - rest);
  h = HistoryView{std::move(buf), 0, live};
}

void TreeWriter::Trim(HistoryView& h, const HistoryLimits& limits) {
  const TimeNs cutoff = SaturatingSub(h.newest(), limits.window_ns);
  while (h.size() > 1 && h.oldest() < cutoff) ++h.begin;
  while (h.size() > static_cast<uint32_t>(limits.max_samples)) ++h.begin;
}

absl::Status TreeWriter::ApplyPut(PutFrame& op, const FieldName& field) {
  // A name found in the index is valid (only valid names get there); others are checked.
  FrameId id = Find(op.name);
  if (id == kNoFrame) {
    FRAMETREE_RETURN_IF_ERROR(
        CheckName(op.name, field, ErrorDetail::Field::kName, op.name, detail_));
  }
  // The frame's current parent, when op.parent names it (no second lookup).
  FrameId same_parent = kNoFrame;
  if (!op.parent.empty()) {
    if (id != kNoFrame) {
      const FrameId p = nodes_.Get(id).parent;
      if (p != kNoFrame && NameOf(p) == op.parent) same_parent = p;
    }
    if (same_parent == kNoFrame) {
      FRAMETREE_RETURN_IF_ERROR(
          CheckName(op.parent, field, ErrorDetail::Field::kParent, op.name, detail_));
    }
  }
  // An error of the whole operation, about its frame.
  const auto refuse = [&](absl::StatusCode code, absl::string_view problem) {
    return Refuse(code, field, ErrorDetail::Field::kNone, op.name,
                  absl::StrCat(" (frame '", op.name, "'): ", problem));
  };
  constexpr absl::StatusCode kInvalid = absl::StatusCode::kInvalidArgument;
  // A static put without a pose keeps the pose of a frame that was static (re-parented or
  // not); a new root, or a root made static, is the identity.
  const bool keep_pose = op.kind == FrameKind::kStatic && op.poses.empty() && id != kNoFrame &&
                         nodes_.Get(id).kind == FrameKind::kStatic;
  if (op.kind == FrameKind::kStatic) {
    if (op.poses.size() > 1) {
      return refuse(kInvalid, absl::StrCat("a static frame takes at most one pose in 'poses', got ",
                                           op.poses.size()));
    }
    if (op.poses.empty() && !keep_pose && !op.parent.empty()) {
      return Refuse(kInvalid, field, ErrorDetail::Field::kPose, op.name,
                    absl::StrCat(": frame '", op.name,
                                 "' needs its pose X_parent_frame (a new static frame, or a "
                                 "dynamic one made static)"));
    }
    if (op.ttl_ns.has_value() && *op.ttl_ns != 0) {
      return refuse(kInvalid, "ttl_ns applies to dynamic frames only");
    }
    if (op.history.has_value()) {
      return refuse(kInvalid, "history limits apply to dynamic frames only");
    }
  } else {
    if (op.ttl_ns.has_value() && *op.ttl_ns < 0) {
      return refuse(kInvalid,
                    absl::StrCat("ttl_ns must be >= 0 (0 removes the TTL), got ", *op.ttl_ns));
    }
    if (op.history.has_value()) {
      if (std::string problem = LimitsProblem(*op.history); !problem.empty()) {
        return refuse(kInvalid, problem);
      }
    }
    for (PoseInput& p : op.poses) {
      if (!p.stamp_ns.has_value()) p.stamp_ns = commit_time_;  // recorded in the event
    }
  }
  FrameId parent = kNoFrame;
  if (!op.parent.empty()) {
    if (op.parent == op.name) {
      return refuse(absl::StatusCode::kFailedPrecondition, "a frame cannot be its own parent");
    }
    parent = same_parent != kNoFrame ? same_parent : Find(op.parent);
    if (parent == kNoFrame) {
      // About the missing parent.
      return Refuse(
          absl::StatusCode::kNotFound, field, ErrorDetail::Field::kParent, op.parent,
          absl::StrCat(": parent frame '", op.parent, "' of frame '", op.name, "' does not exist"));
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
          return refuse(absl::StatusCode::kFailedPrecondition,
                        absl::StrCat("re-parenting under '", op.parent, "' would make a cycle: '",
                                     op.parent, "' is a descendant of '", op.name, "'"));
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

absl::Status TreeWriter::ApplyMove(MoveFrame& op, const FieldName& field) {
  FRAMETREE_RETURN_IF_ERROR(CheckName(op.name, field, ErrorDetail::Field::kName, op.name, detail_));
  const FrameId id = Find(op.name);
  if (id == kNoFrame) {
    return Refuse(absl::StatusCode::kNotFound, field, ErrorDetail::Field::kName, op.name,
                  absl::StrCat(": frame '", op.name, "' to move does not exist"));
  }
  FrameNode& n = MutableNode(id);
  const auto moved = [&](const RigidTransform& X_PC) {
    return op.side == MoveFrame::Side::kInParent ? op.delta * X_PC : X_PC * op.delta;
  };
  if (n.kind == FrameKind::kStatic) {
    n.set_static_X_PC(moved(n.static_X_PC()));
  } else {
    if (n.history.empty()) {
      return Refuse(absl::StatusCode::kFailedPrecondition, field, ErrorDetail::Field::kNone,
                    op.name, absl::StrCat(": dynamic frame '", op.name, "' has no sample to move"));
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

absl::Status TreeWriter::ApplyDelete(const DeleteFrame& op, const FieldName& field) {
  FRAMETREE_RETURN_IF_ERROR(CheckName(op.name, field, ErrorDetail::Field::kName, op.name, detail_));
  const FrameId id = Find(op.name);
  if (id == kNoFrame) {
    return Refuse(absl::StatusCode::kNotFound, field, ErrorDetail::Field::kName, op.name,
                  absl::StrCat(": frame '", op.name, "' to delete does not exist"));
  }
  const FrameNode& n = nodes_.Get(id);
  if (n.child_count > 0 && !op.recursive) {
    ErrorDetail detail;
    detail.frame = op.name;
    for (FrameId d : Descendants(id)) {
      if (nodes_.Get(d).parent == id) {
        detail.example_frame = NameOf(d);
        break;
      }
    }
    detail.reason = absl::StrCat(": frame '", op.name, "' has ", n.child_count, " child frame(s)");
    detail.example_at = detail.reason.size();
    absl::StrAppend(&detail.reason, "; set recursive to delete its subtree");
    return RefuseOp(absl::StatusCode::kFailedPrecondition, field, ErrorDetail::Field::kNone,
                    std::move(detail), detail_);
  }
  DeleteSubtree(id);
  return absl::OkStatus();
}

}  // namespace frametree
