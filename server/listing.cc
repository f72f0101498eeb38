#include "server/listing.h"

#include <algorithm>
#include <utility>

namespace frametree::server {

absl::StatusOr<std::shared_ptr<const Listing>> MakeListing(std::shared_ptr<const Snapshot> snapshot,
                                                           absl::string_view root) {
  std::vector<std::pair<int32_t, FrameId>> by_depth;
  {
    // Sorted by name; the records (without samples) are let go as soon as the ids are known.
    absl::StatusOr<std::vector<FrameRecord>> frames = snapshot->ListFrames(root, false);
    if (!frames.ok()) return frames.status();
    by_depth.reserve(frames->size());
    for (const FrameRecord& frame : *frames) {
      by_depth.emplace_back(frame.depth, snapshot->Find(frame.name));
    }
  }
  std::stable_sort(by_depth.begin(), by_depth.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  auto listing = std::make_shared<Listing>();
  listing->root = std::string(root);
  listing->order.reserve(by_depth.size());
  for (const auto& [depth, id] : by_depth) listing->order.push_back(id);
  listing->snapshot = std::move(snapshot);
  return std::shared_ptr<const Listing>(std::move(listing));
}

size_t WalkListing(const Listing& listing, const Caller& caller, size_t from, int max_frames,
                   absl::FunctionRef<bool(const FrameRecord&)> add) {
  const Snapshot& snapshot = *listing.snapshot;
  const size_t end = listing.order.size();
  size_t i = std::min(from, end);
  const size_t scan_end = i + std::min(end - i, kMaxScan);
  int taken = 0;
  for (; i < scan_end && taken < max_frames; ++i) {
    const std::string& name = snapshot.Name(listing.order[i]);
    if (!caller.MayRead(name)) continue;
    absl::StatusOr<FrameRecord> record = snapshot.GetFrame(name, true);
    if (!record.ok()) continue;  // cannot happen: the id is of this snapshot
    if (!add(*record)) break;
    ++taken;
  }
  return i;
}

int64_t ReadableCount(const Listing& listing, const Caller& caller) {
  if (!caller.authenticated()) return static_cast<int64_t>(listing.order.size());
  int64_t count = 0;
  for (FrameId id : listing.order) count += caller.MayRead(listing.snapshot->Name(id)) ? 1 : 0;
  return count;
}

std::shared_ptr<const Listing> ListingCache::Find(int64_t revision, absl::string_view root,
                                                  absl::Time now) {
  std::vector<std::shared_ptr<const Listing>> dropped;  // let go after the lock
  absl::MutexLock lock(&mu_);
  DropLocked(now, &dropped);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->listing->snapshot->revision() == revision && it->listing->root == root) {
      it->used = now;
      entries_.splice(entries_.begin(), entries_, it);
      return entries_.front().listing;
    }
  }
  return nullptr;
}

void ListingCache::Put(std::shared_ptr<const Listing> listing, absl::Time now) {
  if (listing->bytes() > limits_.max_bytes || limits_.max_listings <= 0) return;
  std::vector<std::shared_ptr<const Listing>> dropped;  // let go after the lock
  absl::MutexLock lock(&mu_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->listing->snapshot->revision() == listing->snapshot->revision() &&
        it->listing->root == listing->root) {
      it->used = now;  // another caller made the same one meanwhile: keep the held one
      entries_.splice(entries_.begin(), entries_, it);
      return;
    }
  }
  bytes_ += listing->bytes();
  entries_.push_front(Entry{std::move(listing), now});
  DropLocked(now, &dropped);
}

void ListingCache::DropIdle(absl::Time now) {
  std::vector<std::shared_ptr<const Listing>> dropped;  // let go after the lock
  absl::MutexLock lock(&mu_);
  DropLocked(now, &dropped);
}

int ListingCache::size() {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(entries_.size());
}

void ListingCache::DropLocked(absl::Time now,
                              std::vector<std::shared_ptr<const Listing>>* dropped) {
  while (!entries_.empty() &&
         (static_cast<int>(entries_.size()) > limits_.max_listings || bytes_ > limits_.max_bytes ||
          entries_.back().used < now - limits_.idle)) {
    bytes_ -= entries_.back().listing->bytes();
    dropped->push_back(std::move(entries_.back().listing));
    entries_.pop_back();
  }
}

}  // namespace frametree::server
