// The copy-on-write node table (internal/persistent_table.h) across chunk, group and super
// boundaries: a write changes only its copy, older tables read what they read, and what a
// write replaced is counted.
#include "internal/persistent_table.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

#include "gtest/gtest.h"

namespace frametree {
namespace tree_internal {
namespace {

using Table = PersistentTable<int64_t>;

// Appends `n` items valued base + index, in one builder.
Table Append(const Table& from, int32_t n, int64_t base) {
  Table::Builder b(from);
  for (int32_t k = 0; k < n; ++k) {
    const FrameId i = b.Grow();
    b.Mutable(i, [](int64_t&) {}) = base + i;
  }
  return std::move(b).Build();
}

TEST(PersistentTable, WritesAcrossSupersLeaveOlderTablesAsTheyWere) {
  constexpr int32_t kN = 3 * Table::kItemsPerSuper + 100;  // four supers, the last partial
  Table t;
  for (int32_t done = 0; done < kN; done += 10000) t = Append(t, std::min(10000, kN - done), 0);
  ASSERT_EQ(t.size(), kN);
  for (FrameId i = 0; i < kN; ++i) ASSERT_EQ(t[i], i) << i;
  // Items at the edges of chunks, groups and supers.
  const std::vector<FrameId> edges = {0,
                                      7,
                                      8,
                                      Table::kItemsPerGroup - 1,
                                      Table::kItemsPerGroup,
                                      Table::kItemsPerSuper - 1,
                                      Table::kItemsPerSuper,
                                      2 * Table::kItemsPerSuper + 5,
                                      kN - 1};
  Table::Builder b(t);
  int copied = 0;
  for (FrameId i : edges) b.Mutable(i, [&](int64_t&) { ++copied; }) = -i - 1;
  // 0 and 7 share a chunk: eight chunks copied, each calling on_copy on its 8 items.
  EXPECT_EQ(copied, 8 * 8);
  int changed = 0;
  const std::size_t replaced = b.ReplacedBytes([&](int64_t old, int64_t now) {
    if (old != now) ++changed;
    return std::size_t{0};
  });
  EXPECT_EQ(changed, static_cast<int>(edges.size()));
  // The list of supers (its array holds 4, and up to as many again of growth room), 4
  // supers, 6 groups (0, 1, 63, 64, 128, the last) and 8 chunks.
  const std::size_t expected =
      Table::VectorBlockBytes(Table::Supers(4)) + 4 * SharedBlockBytes<Table::Super>() +
      6 * SharedBlockBytes<Table::Group>() + 8 * SharedBlockBytes<Table::Chunk>();
  EXPECT_GE(replaced, expected);
  EXPECT_LE(replaced, expected + 4 * sizeof(std::shared_ptr<const Table::Super>));
  const Table next = std::move(b).Build();
  EXPECT_FALSE(next.SharesWith(t));
  for (FrameId i = 0; i < kN; ++i) {
    const bool edge = std::find(edges.begin(), edges.end(), i) != edges.end();
    ASSERT_EQ(next[i], edge ? -i - 1 : i) << i;
    ASSERT_EQ(t[i], i) << i;
  }
  // A table that grows into a new super after the write.
  const Table grown = Append(next, Table::kItemsPerSuper, 1'000'000);
  EXPECT_EQ(grown.size(), kN + Table::kItemsPerSuper);
  EXPECT_EQ(grown[kN], 1'000'000 + kN);
  EXPECT_EQ(grown[grown.size() - 1], 1'000'000 + grown.size() - 1);
  EXPECT_EQ(grown[Table::kItemsPerSuper], -Table::kItemsPerSuper - 1);
  EXPECT_EQ(next.size(), kN);
}

}  // namespace
}  // namespace tree_internal
}  // namespace frametree
