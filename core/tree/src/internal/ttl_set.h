// The frames with a TTL, for the expiry sweep: their ids ascending, in shards of 4,096 ids, each
// shard shared between snapshots until a write changes which of its frames have a TTL. A write
// that adds or removes one such frame copies one shard (at most 4,096 ids) and the list of
// shards (one pointer per 4,096 ids of the tree), never the whole set.
#ifndef FRAMETREE_CORE_TREE_SRC_INTERNAL_TTL_SET_H_
#define FRAMETREE_CORE_TREE_SRC_INTERNAL_TTL_SET_H_

#include <algorithm>
#include <cstddef>
#include <iterator>
#include <memory>
#include <vector>

#include "frametree/core/frame_tree_types.h"

namespace frametree::tree_internal {

class TtlSet {
 public:
  static constexpr int kShardBits = 12;
  using Shard = std::vector<FrameId>;

  // Calls fn(id) for every id of the set, ascending.
  template <typename Fn>
  void ForEach(Fn fn) const {
    for (const std::shared_ptr<const Shard>& shard : shards_) {
      if (shard == nullptr) continue;
      for (FrameId id : *shard) fn(id);
    }
  }
  std::size_t size() const {
    std::size_t n = 0;
    for (const auto& shard : shards_) n += shard ? shard->size() : 0;
    return n;
  }

  // `base` (null: empty) with `gained` added and `lost` removed, both ascending, `gained` none
  // of base's ids and `lost` only base's; null for an empty result. `replaced_bytes` grows by
  // the bytes of base that the result no longer shares (its shard list, the shards changed).
  static std::shared_ptr<const TtlSet> With(const std::shared_ptr<const TtlSet>& base,
                                            const std::vector<FrameId>& gained,
                                            const std::vector<FrameId>& lost,
                                            std::size_t* replaced_bytes) {
    if (gained.empty() && lost.empty()) return base;
    auto next = std::make_shared<TtlSet>(base ? *base : TtlSet());
    if (base)
      *replaced_bytes += sizeof(TtlSet) + base->shards_.capacity() * sizeof(base->shards_[0]);
    auto g = gained.begin(), l = lost.begin();
    while (g != gained.end() || l != lost.end()) {
      // The next shard either list touches, and both lists' ids in it.
      const FrameId first = std::min(g != gained.end() ? *g : *l, l != lost.end() ? *l : *g);
      const std::size_t s = static_cast<std::size_t>(first) >> kShardBits;
      const FrameId end = static_cast<FrameId>((s + 1) << kShardBits);
      const auto g_end = std::lower_bound(g, gained.end(), end);
      const auto l_end = std::lower_bound(l, lost.end(), end);
      if (s >= next->shards_.size()) next->shards_.resize(s + 1);
      const Shard none;
      const Shard& old = next->shards_[s] ? *next->shards_[s] : none;
      if (next->shards_[s]) *replaced_bytes += sizeof(Shard) + old.capacity() * sizeof(FrameId);
      auto shard = std::make_shared<Shard>();
      shard->reserve(old.size() + static_cast<std::size_t>(g_end - g));
      Shard kept;
      std::set_difference(old.begin(), old.end(), l, l_end, std::back_inserter(kept));
      std::merge(kept.begin(), kept.end(), g, g_end, std::back_inserter(*shard));
      next->shards_[s] = shard->empty() ? nullptr : std::shared_ptr<const Shard>(std::move(shard));
      g = g_end;
      l = l_end;
    }
    while (!next->shards_.empty() && next->shards_.back() == nullptr) next->shards_.pop_back();
    if (next->shards_.empty()) return nullptr;
    return next;
  }

 private:
  std::vector<std::shared_ptr<const Shard>> shards_;
};

}  // namespace frametree::tree_internal

#endif  // FRAMETREE_CORE_TREE_SRC_INTERNAL_TTL_SET_H_
