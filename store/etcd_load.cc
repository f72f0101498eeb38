#include "store/etcd_load.h"

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"
#include "store/etcd_grpc.h"
#include "store/etcd_values.h"

namespace frametree::store::etcd {

absl::StatusOr<Loaded> LoadPrefix(etcdserverpb::KV::Stub* kv, const Keys& keys,
                                  const EtcdOptions& options, const ReadRecords& read_records) {
  Loaded out;
  absl::StatusOr<int64_t> read = RangePaged(
      kv, keys.guard, "", 0, 1, false, options.request_timeout,
      [&](const mvccpb::KeyValue& k) -> absl::Status {
        FRAMETREE_ASSIGN_OR_RETURN(GuardValue g, DecodeGuardValue(k.value()));
        out.guard_revision = k.mod_revision();
        out.state.revision = g.fence ? g.fence_tree_revision : k.mod_revision();
        out.state.commit_time_ns = g.fence ? g.fence_commit_time_ns : g.event.commit_time_ns;
        return absl::OkStatus();
      });
  if (!read.ok()) return read.status();
  const int64_t at = *read;
  out.header_revision = at;
  // At most one marker exists (a staged batch commits only once the last one is folded).
  std::map<std::string, std::optional<std::string>> staged;  // frame -> record value
  int64_t staged_revision = 0;
  struct Marker {
    std::string id;
    int64_t revision;
    int64_t record_chunks;
  };
  std::vector<Marker> markers;
  read = RangePaged(kv, keys.committed, PrefixEnd(keys.committed), at, 100, false,
                    options.request_timeout, [&](const mvccpb::KeyValue& k) -> absl::Status {
                      FRAMETREE_ASSIGN_OR_RETURN(CommitMarker m, DecodeCommitMarker(k.value()));
                      markers.push_back(Marker{k.key().substr(keys.committed.size()),
                                               k.mod_revision(), m.record_chunks});
                      return absl::OkStatus();
                    });
  if (!read.ok()) return read.status();
  for (const auto& [id, revision, record_chunks] : markers) {
    std::vector<StagedRecord> records;
    int64_t chunks = 0;
    FRAMETREE_RETURN_IF_ERROR(read_records(id, at, &records, &chunks));
    // Every record chunk the marker names, no fewer and no more: a load never silently
    // misses part of a committed batch.
    if (chunks != record_chunks) {
      return absl::DataLossError(absl::StrCat("etcd store: committed batch ", id, " has ", chunks,
                                              " record chunks at revision ", at,
                                              ", its commit marker names ", record_chunks));
    }
    for (StagedRecord& r : records) staged[r.name] = std::move(r.value);
    staged_revision = revision;
  }
  const auto add_staged = [&](const std::string& name, const std::string& value) {
    FRAMETREE_ASSIGN_OR_RETURN(FrameRecord r, DecodeFrameValue(name, value));
    r.modified_revision = staged_revision;
    out.state.frames.push_back(std::move(r));
    return absl::OkStatus();
  };
  // Frame keys and staged records merged in name order.
  auto next = staged.begin();
  read = RangePaged(kv, keys.frames, PrefixEnd(keys.frames), at, options.load_page_keys, false,
                    options.request_timeout, [&](const mvccpb::KeyValue& k) -> absl::Status {
                      const std::string name = k.key().substr(keys.frames.size());
                      for (; next != staged.end() && next->first <= name; ++next) {
                        if (next->second)
                          FRAMETREE_RETURN_IF_ERROR(add_staged(next->first, *next->second));
                      }
                      if (staged.count(name) != 0) return absl::OkStatus();
                      FRAMETREE_ASSIGN_OR_RETURN(
                          FrameRecord r, DecodeFrameKeyValue(name, k.value(), k.mod_revision()));
                      out.state.frames.push_back(std::move(r));
                      return absl::OkStatus();
                    });
  if (!read.ok()) return read.status();
  for (; next != staged.end(); ++next) {
    if (next->second) FRAMETREE_RETURN_IF_ERROR(add_staged(next->first, *next->second));
  }
  return out;
}

}  // namespace frametree::store::etcd
