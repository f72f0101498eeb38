#include "web/gateway/tree_feed.h"

#include <algorithm>
#include <unordered_set>
#include <utility>

namespace frametree::web {
namespace {
// Bit-for-bit equality of two transforms (RigidTransform has no operator==: IsApprox is for
// tolerances; here "the same edge" means nothing to send).
bool SameBits(const RigidTransform& a, const RigidTransform& b) {
  const Quaternion ar = a.dual_quaternion().real(), ad = a.dual_quaternion().dual();
  const Quaternion br = b.dual_quaternion().real(), bd = b.dual_quaternion().dual();
  return ar.w() == br.w() && ar.x() == br.x() && ar.y() == br.y() && ar.z() == br.z() &&
         ad.w() == bd.w() && ad.x() == bd.x() && ad.y() == bd.y() && ad.z() == bd.z();
}
}  // namespace

TreeFeed::TreeFeed(const Mirror& mirror, std::vector<Sink> sinks)
    : mirror_(mirror), sinks_(std::move(sinks)) {
  thread_ = std::thread([this] { Run(); });
}

TreeFeed::~TreeFeed() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void TreeFeed::Notify(int64_t revision) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    notified_ = revision;
  }
  wake_.notify_one();
}

int64_t TreeFeed::revision() const {
  std::lock_guard<std::mutex> lock(mu_);
  return revision_;
}

void TreeFeed::Run() {
  int64_t done = 0;  // the last revision turned into a delta
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      // A second's timeout also catches a revision published before the feed's Notify was
      // wired (the first copy may land while the gateway starts).
      wake_.wait_for(lock, std::chrono::seconds(1), [&] { return stop_ || notified_ != done; });
      if (stop_) return;
    }
    const MirrorStatus status = mirror_.status();
    if (status.revision == 0) continue;  // no copy yet
    // Another history (a restarted memory server) or a fresh copy: compare every frame's edge
    // by value, since revision numbers then say nothing about what the listeners hold.
    const bool by_value =
        status.incarnation != incarnation_ || status.resyncs != resyncs_ || status.revision < done;
    incarnation_ = status.incarnation;
    resyncs_ = status.resyncs;
    const int64_t newest = status.revision;
    if (newest == done && !by_value) continue;
    // One delta per revision while the mirror retains them; else one for the newest.
    int64_t from =
        by_value || newest - done > mirror_.options().retained_revisions ? newest : done + 1;
    for (int64_t r = from; r <= newest; ++r) {
      absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = mirror_.snapshot(r);
      if (!snapshot.ok()) {
        snapshot = mirror_.snapshot(0);  // dropped meanwhile: the newest covers it
        if (!snapshot.ok()) break;
        r = (*snapshot)->revision();
      }
      if ((*snapshot)->revision() == done && !by_value) continue;  // a gap in the numbers
      std::shared_ptr<Delta> delta = Diff(**snapshot, by_value && r == from);
      done = (*snapshot)->revision();
      {
        std::lock_guard<std::mutex> lock(mu_);
        revision_ = done;
      }
      for (const Sink& sink : sinks_) sink(delta);
      r = std::max(r, done);
    }
  }
}

std::shared_ptr<Delta> TreeFeed::Diff(const Snapshot& snapshot, bool by_value) {
  auto delta = std::make_shared<Delta>();
  delta->revision = snapshot.revision();
  delta->commit_time_ns = snapshot.commit_time_ns();
  absl::StatusOr<std::vector<FrameRecord>> frames = snapshot.ListFrames("", false);
  if (!frames.ok()) return delta;
  std::unordered_set<std::string> present;
  present.reserve(frames->size());
  for (const FrameRecord& f : *frames) {
    if (f.parent.empty()) continue;  // a root: no edge
    present.insert(f.name);
    auto known = sent_revision_.find(f.name);
    auto edge = sent_.find(f.name);
    if (!by_value && known != sent_revision_.end() && known->second == f.modified_revision &&
        edge != sent_.end() && edge->second.parent == f.parent) {
      continue;  // unchanged since it was sent
    }
    std::optional<Sample> newest = snapshot.NewestSample(f.name);
    if (!newest) continue;  // a dynamic frame without samples yet
    Edge e{f.parent, f.kind == FrameKind::kStatic ? f.last_arrival_ns : newest->stamp_ns,
           newest->X_PC};
    sent_revision_[f.name] = f.modified_revision;
    if (edge != sent_.end() && edge->second.parent == e.parent &&
        edge->second.stamp_ns == e.stamp_ns && SameBits(edge->second.X_PC, e.X_PC)) {
      continue;  // the same edge (a resync that changed nothing here)
    }
    sent_[f.name] = e;
    delta->changed.emplace_back(f.name, std::move(e));
  }
  for (auto it = sent_.begin(); it != sent_.end();) {
    if (present.contains(it->first)) {
      ++it;
      continue;
    }
    delta->removed.push_back(it->first);
    sent_revision_.erase(it->first);
    it = sent_.erase(it);
  }
  return delta;
}

}  // namespace frametree::web
