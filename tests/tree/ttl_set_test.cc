// The expiry sweep's set of TTL frames (internal/ttl_set.h): after any sequence of additions and
// removals it holds exactly the ids a plain set holds, ascending; an older set is unchanged by a
// newer one; a change copies one shard and the shard list, counted as replaced, never the rest.
#include "internal/ttl_set.h"

#include <cstddef>
#include <memory>
#include <random>
#include <set>
#include <vector>

#include "gtest/gtest.h"

namespace frametree {
namespace tree_internal {
namespace {

std::vector<FrameId> Ids(const std::shared_ptr<const TtlSet>& set) {
  std::vector<FrameId> ids;
  if (set) set->ForEach([&](FrameId id) { ids.push_back(id); });
  return ids;
}

TEST(TtlSet, RandomChangesMatchAPlainSetAndLeaveOlderSetsAlone) {
  std::mt19937 rng(20261222);
  std::set<FrameId> model;
  std::shared_ptr<const TtlSet> set;
  std::vector<std::pair<std::shared_ptr<const TtlSet>, std::vector<FrameId>>> older;
  for (int step = 0; step < 300; ++step) {
    // Up to 40 ids over 5 shards' range, each added if absent or removed if present.
    std::set<FrameId> gained, lost;
    const int changes = static_cast<int>(rng() % 40);
    for (int k = 0; k < changes; ++k) {
      const FrameId id = static_cast<FrameId>(rng() % (5 << TtlSet::kShardBits));
      if (gained.count(id) || lost.count(id)) continue;
      (model.count(id) ? lost : gained).insert(id);
    }
    std::size_t replaced = 0;
    std::shared_ptr<const TtlSet> next =
        TtlSet::With(set, std::vector<FrameId>(gained.begin(), gained.end()),
                     std::vector<FrameId>(lost.begin(), lost.end()), &replaced);
    for (FrameId id : gained) model.insert(id);
    for (FrameId id : lost) model.erase(id);
    if (gained.empty() && lost.empty()) {
      EXPECT_EQ(next, set) << "step " << step;
      EXPECT_EQ(replaced, 0u);
    } else if (set != nullptr) {
      EXPECT_GT(replaced, 0u) << "step " << step;
    }
    ASSERT_EQ(Ids(next), std::vector<FrameId>(model.begin(), model.end())) << "step " << step;
    EXPECT_EQ(next == nullptr, model.empty());
    if (next) {
      EXPECT_EQ(next->size(), model.size());
    }
    older.emplace_back(set, Ids(set));
    set = next;
  }
  for (const auto& [old, ids] : older) EXPECT_EQ(Ids(old), ids);
}

TEST(TtlSet, OneChangeInABigSetReplacesOneShardAndTheShardList) {
  // 100,000 TTL frames (the even ids below 200,000), then one more: what the second set no
  // longer shares of the first is one shard (2,048 of its ids) and the list of 49 shards, not
  // 100,000 ids.
  std::vector<FrameId> all;
  for (FrameId id = 0; id < 100000; ++id) all.push_back(2 * id);
  std::size_t replaced = 0;
  std::shared_ptr<const TtlSet> big = TtlSet::With(nullptr, all, {}, &replaced);
  EXPECT_EQ(replaced, 0u);
  ASSERT_EQ(big->size(), all.size());
  std::shared_ptr<const TtlSet> more = TtlSet::With(big, {77777}, {}, &replaced);
  EXPECT_EQ(more->size(), all.size() + 1);
  EXPECT_GE(replaced, (std::size_t{1} << TtlSet::kShardBits) / 2 * sizeof(FrameId));
  EXPECT_LT(replaced, 4 * (std::size_t{1} << TtlSet::kShardBits) * sizeof(FrameId));
  EXPECT_EQ(Ids(big), all);
  // Removing every id of the set empties it.
  replaced = 0;
  std::vector<FrameId> every = Ids(more);
  EXPECT_EQ(TtlSet::With(more, {}, every, &replaced), nullptr);
  EXPECT_GT(replaced, every.size() * sizeof(FrameId));
}

}  // namespace
}  // namespace tree_internal
}  // namespace frametree
