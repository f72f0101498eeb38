#include "server/mirror_feed.h"

#include <algorithm>
#include <limits>
#include <optional>
#include <variant>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "google/protobuf/io/coded_stream.h"
#include "wire/frame_record.h"
#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::server {

bool InSubtree(const Snapshot& snapshot, absl::string_view name, absl::string_view root) {
  std::string current(name);
  for (int guard = 0; guard < 1 << 20; ++guard) {
    if (current == root) return true;
    absl::StatusOr<FrameRecord> record = snapshot.GetFrame(current, false);
    if (!record.ok() || record->parent.empty()) return false;
    current = record->parent;
  }
  return false;
}

namespace {

// The bytes a length-delimited field of `size` bytes takes in its message.
size_t FieldBytes(size_t size) {
  return 1 + google::protobuf::io::CodedOutputStream::VarintSize64(size) + size;
}

void ToStored(const Sample& sample, v1::StoredSample* out) {
  out->set_stamp_ns(sample.stamp_ns);
  const DualQuaternion& q = sample.X_PC.dual_quaternion();
  wire::ToProto(q.real(), out->mutable_pose()->mutable_real());
  wire::ToProto(q.dual(), out->mutable_pose()->mutable_dual());
}

// The stamps `event` wrote samples of dynamic frame `name` at, ascending, without repeats.
std::vector<TimeNs> WrittenStamps(const ChangeEvent& event, const std::string& name) {
  std::vector<TimeNs> stamps;
  for (const FrameOp& op : event.batch.ops) {
    if (const auto* put = std::get_if<PutFrame>(&op); put != nullptr && put->name == name) {
      for (const PoseInput& pose : put->poses) {
        stamps.push_back(pose.stamp_ns.value_or(event.commit_time_ns));
      }
    } else if (const auto* move = std::get_if<MoveFrame>(&op);
               move != nullptr && move->name == name) {
      stamps.push_back(move->stamp_ns.value_or(event.commit_time_ns));
    }
  }
  std::sort(stamps.begin(), stamps.end());
  stamps.erase(std::unique(stamps.begin(), stamps.end()), stamps.end());
  return stamps;
}

bool SameLimits(const HistoryLimits& a, const HistoryLimits& b) {
  return a.window_ns == b.window_ns && a.max_samples == b.max_samples;
}

// Whether an operation of `event` set the history limits of `name` (a batch may trim with one
// limit and restore the old one: the history is then not what merging the samples gives).
bool SetsLimits(const ChangeEvent& event, const std::string& name) {
  for (const FrameOp& op : event.batch.ops) {
    const auto* put = std::get_if<PutFrame>(&op);
    if (put != nullptr && put->name == name && put->history.has_value()) return true;
  }
  return false;
}

// The frames of `root`'s subtree in `snapshot` that `caller` may read.
absl::flat_hash_set<std::string> ReadableUnder(const Snapshot& snapshot, const std::string& root,
                                               const Caller& caller) {
  absl::flat_hash_set<std::string> out;
  absl::StatusOr<std::vector<FrameRecord>> all = snapshot.ListFrames(root, false);
  if (!all.ok()) return out;
  for (const FrameRecord& f : *all) {
    if (caller.MayRead(f.name)) out.insert(f.name);
  }
  return out;
}

}  // namespace

size_t AppendFullChange(const FrameRecord& frame, size_t from, v1::FrameChange::Kind kind,
                        const StreamView& view, size_t budget, v1::WatchTreeEvent* out) {
  v1::FrameChange change;
  change.set_kind(kind);
  wire::ToProto(frame, change.mutable_frame());
  change.set_full(true);
  change.set_view_root(view.IsViewRoot(frame));
  if (frame.last_arrival_ns != 0) {
    *change.mutable_last_arrival() = wire::ToTimestamp(frame.last_arrival_ns);
  }
  const bool first = out->changes_size() == 0;
  size_t used = FieldBytes(change.ByteSizeLong()) + 10;  // + the length's growth
  if (used > budget && !first) return from;
  // A sample's most bytes (a 10-byte stamp, eight non-zero doubles), so that a part is
  // bounded without sizing every sample: the history, tag and length included.
  constexpr size_t kMostSampleBytes = 2 + (1 + 10) + 2 + 2 * (2 + 4 * 9);
  size_t i = from;
  if (budget > used) {
    const size_t fit = (budget - used) / kMostSampleBytes;
    const size_t end = std::min(frame.samples.size(), from + std::max<size_t>(fit, first ? 1 : 0));
    change.mutable_history()->Reserve(static_cast<int>(end - from));
    for (; i < end; ++i) ToStored(frame.samples[i], change.add_history());
  } else if (first && from < frame.samples.size()) {
    ToStored(frame.samples[i++], change.add_history());  // every part makes progress
  }
  if (i < frame.samples.size()) change.set_history_continues(true);
  if (i == from && from > 0 && !first) return from;  // a continuation with nothing in it
  *out->add_changes() = std::move(change);
  return i;
}

bool AppendSnapshotFrame(const FrameRecord& frame, const StreamView& view, size_t max_bytes,
                         size_t* next_sample, size_t* bytes, v1::WatchTreeEvent* out) {
  const int had = out->changes_size();
  *next_sample = AppendFullChange(frame, *next_sample, v1::FrameChange::KIND_CREATED, view,
                                  max_bytes - std::min(*bytes, max_bytes), out);
  const bool appended = out->changes_size() > had;
  if (appended) *bytes += FieldBytes(out->changes(had).ByteSizeLong());
  // Not in this part at all (a frame without samples too), or not all of it.
  if (!appended || *next_sample < frame.samples.size()) return false;
  *next_sample = 0;
  return true;
}

bool MirrorEvent(const ChangeEvent& event, const Snapshot* before, const Snapshot& after,
                 const StreamView& view, v1::WatchTreeEvent* out) {
  out->set_revision(event.revision);
  *out->mutable_commit_time() = wire::ToTimestamp(event.commit_time_ns);
  out->set_authority(event.authority);
  constexpr size_t kWhole = std::numeric_limits<size_t>::max() / 2;
  const bool subtree = !view.root.empty();
  // Frames already in `out`: a frame that entered a subtree view brings its descendants.
  absl::flat_hash_set<std::string> sent;
  for (const FrameChange& change : event.changes) {
    const std::string& name = change.frame;
    if (!view.caller.MayRead(name)) continue;
    if (change.kind == ChangeKind::kDeleted || change.kind == ChangeKind::kExpired) {
      if (subtree) {
        if (before == nullptr) return false;
        if (!InSubtree(*before, name, view.root)) continue;
      }
      v1::FrameChange* gone = out->add_changes();
      gone->set_kind(wire::ToProto(change.kind));
      gone->mutable_frame()->set_name(name);
      gone->mutable_frame()->set_parent(change.parent);
      continue;
    }
    absl::StatusOr<FrameRecord> now = after.GetFrame(name, true);
    if (!now.ok()) continue;  // not in the event's own snapshot: cannot happen
    std::optional<FrameRecord> old;
    if (before != nullptr) {
      if (absl::StatusOr<FrameRecord> r = before->GetFrame(name, false); r.ok()) {
        old = *std::move(r);
      }
    } else if (subtree) {
      return false;  // whether it was in the view before is unknown
    }
    const bool in_after = !subtree || InSubtree(after, name, view.root);
    const bool in_before = old.has_value() && (!subtree || InSubtree(*before, name, view.root));
    if (!in_after) {
      if (in_before) {
        v1::FrameChange* left = out->add_changes();
        left->set_kind(v1::FrameChange::KIND_DELETED);
        left->mutable_frame()->set_name(name);
        left->mutable_frame()->set_parent(now->parent);
        left->set_left_view(true);
      }
      continue;
    }
    if (sent.contains(name)) continue;
    const bool full = change.kind != ChangeKind::kUpdated || now->kind == FrameKind::kStatic ||
                      !in_before || old->kind != now->kind || old->parent != now->parent ||
                      !SameLimits(old->history, now->history) || SetsLimits(event, name);
    if (full) {
      AppendFullChange(*now, 0, wire::ToProto(change.kind), view, kWhole, out);
      sent.insert(name);
      if (subtree && !in_before) {
        // It entered the view (re-parented into the subtree) with its descendants.
        absl::StatusOr<std::vector<FrameRecord>> below = after.ListFrames(name, true);
        if (below.ok()) {
          wire::SortParentsFirst(*below);
          for (const FrameRecord& frame : *below) {
            if (frame.name == name || sent.contains(frame.name) ||
                !view.caller.MayRead(frame.name)) {
              continue;
            }
            AppendFullChange(frame, 0, v1::FrameChange::KIND_CREATED, view, kWhole, out);
            sent.insert(frame.name);
          }
        }
      }
      continue;
    }
    // Updated in place: the samples written, as stored.
    v1::FrameChange* delta = out->add_changes();
    delta->set_kind(v1::FrameChange::KIND_UPDATED);
    wire::ToProto(*now, delta->mutable_frame());
    // The copy holds the newest sample itself: its pose is not sent again (half the bytes of a
    // one-sample event, which every mirror parses).
    delta->mutable_frame()->clear_pose();
    delta->set_view_root(view.IsViewRoot(*now));
    const std::vector<Sample>& history = now->samples;
    for (TimeNs stamp : WrittenStamps(event, name)) {
      auto it = std::lower_bound(history.begin(), history.end(), stamp,
                                 [](const Sample& s, TimeNs t) { return s.stamp_ns < t; });
      if (it != history.end() && it->stamp_ns == stamp) ToStored(*it, delta->add_written());
    }
  }
  if (subtree && view.caller.authenticated()) {
    // A caller limited to prefixes sees frames below one it may not read as roots of their
    // own: a move or deletion anywhere (of a frame it may not read, too) can take such frames
    // in or out of the subtree unseen by the changes above. The readable frames under the root
    // before and after tell.
    bool moved = false;
    for (const FrameChange& change : event.changes) {
      moved = moved || change.kind == ChangeKind::kReparented ||
              change.kind == ChangeKind::kDeleted || change.kind == ChangeKind::kExpired;
    }
    if (moved) {
      if (before == nullptr) return false;
      absl::flat_hash_set<std::string> told;
      for (const v1::FrameChange& c : out->changes()) told.insert(c.frame().name());
      const absl::flat_hash_set<std::string> was = ReadableUnder(*before, view.root, view.caller);
      const absl::flat_hash_set<std::string> is = ReadableUnder(after, view.root, view.caller);
      for (const std::string& name : was) {
        if (is.contains(name) || told.contains(name)) continue;
        absl::StatusOr<FrameRecord> gone = after.GetFrame(name, false);
        v1::FrameChange* left = out->add_changes();
        left->set_kind(v1::FrameChange::KIND_DELETED);
        left->mutable_frame()->set_name(name);
        left->mutable_frame()->set_parent(gone.ok() ? gone->parent : "");
        left->set_left_view(gone.ok());
      }
      absl::StatusOr<std::vector<FrameRecord>> entered = after.ListFrames(view.root, true);
      if (entered.ok()) {
        wire::SortParentsFirst(*entered);
        for (const FrameRecord& frame : *entered) {
          if (!is.contains(frame.name) || was.contains(frame.name) || told.contains(frame.name)) {
            continue;
          }
          AppendFullChange(frame, 0, v1::FrameChange::KIND_CREATED, view, kWhole, out);
        }
      }
    }
  }
  return true;
}

std::shared_ptr<const v1::WatchTreeEvent> MakeMirrorEvent(const FrameTree& tree,
                                                          const ChangeEvent& event,
                                                          const StreamView& view) {
  absl::StatusOr<std::shared_ptr<const Snapshot>> after = tree.SnapshotAt(event.revision);
  if (!after.ok()) return nullptr;
  absl::StatusOr<std::shared_ptr<const Snapshot>> before = tree.SnapshotAt(event.revision - 1);
  auto out = std::make_shared<v1::WatchTreeEvent>();
  if (!MirrorEvent(event, before.ok() ? before->get() : nullptr, **after, view, out.get())) {
    return nullptr;
  }
  out->set_server_revision(tree.revision());
  return out;
}

std::shared_ptr<const v1::WatchTreeEvent> SharedMirrorEvents::Get(const FrameTree& tree,
                                                                  const ChangeEvent& event,
                                                                  const std::string& root) {
  {
    absl::MutexLock lock(&mu_);
    if (revision_ == event.revision) {
      auto it = by_root_.find(root);
      if (it != by_root_.end()) return it->second;
    }
  }
  std::shared_ptr<const v1::WatchTreeEvent> made =
      MakeMirrorEvent(tree, event, StreamView{root, Caller()});
  if (made == nullptr) return nullptr;
  absl::MutexLock lock(&mu_);
  if (event.revision > revision_) {
    revision_ = event.revision;
    by_root_.clear();
  }
  if (event.revision == revision_) return by_root_.emplace(root, made).first->second;
  return made;  // an older revision (a stream behind the others): not kept
}

}  // namespace frametree::server
