#include <cstdint>
#include <memory>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "frametree/core/status_macros.h"
#include "store/etcd_store.h"

namespace frametree::store {

absl::StatusOr<EtcdOptions> ParseEtcdSpec(const std::string& spec) {
  constexpr absl::string_view kScheme = "etcd://";
  if (!absl::StartsWith(spec, kScheme)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--store: '", spec, "' does not start with etcd://"));
  }
  absl::string_view rest = absl::string_view(spec).substr(kScheme.size());
  EtcdOptions options;
  const size_t slash = rest.find('/');
  absl::string_view hosts = rest.substr(0, slash);
  if (slash != absl::string_view::npos) {
    std::string prefix(rest.substr(slash));
    while (prefix.size() > 1 && prefix.back() == '/') prefix.pop_back();
    if (prefix == "/") {
      return absl::InvalidArgumentError(absl::StrCat(
          "--store: '", spec, "' has an empty key prefix (e.g. etcd://127.0.0.1:2379/frametree)"));
    }
    options.prefix = prefix;
  }
  for (absl::string_view h : absl::StrSplit(hosts, ',', absl::SkipEmpty())) {
    const size_t colon = h.rfind(':');
    uint32_t port = 0;
    if (colon == absl::string_view::npos || colon == 0 ||
        !absl::SimpleAtoi(h.substr(colon + 1), &port) || port == 0 || port > 65535) {
      return absl::InvalidArgumentError(absl::StrCat("--store: etcd endpoint '", h, "' in '", spec,
                                                     "' is not HOST:PORT (e.g. 127.0.0.1:2379)"));
    }
    options.endpoints.emplace_back(h);
  }
  if (options.endpoints.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--store: '", spec, "' names no etcd endpoint (e.g. etcd://127.0.0.1:2379/frametree)"));
  }
  return options;
}

// A store spec of any kind: etcd:// for a replica, else a local store (OpenStore).
absl::StatusOr<std::unique_ptr<Store>> OpenAnyStore(const std::string& spec) {
  if (!absl::StartsWith(spec, "etcd://")) {
    FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<LocalStore> local, OpenStore(spec));
    return std::make_unique<Store>(std::move(local));
  }
  FRAMETREE_ASSIGN_OR_RETURN(EtcdOptions options, ParseEtcdSpec(spec));
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<ReplicatedStore> store, OpenEtcdStore(options));
  return std::make_unique<Store>(std::move(store));
}

}  // namespace frametree::store
