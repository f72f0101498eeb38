#include "store/store.h"

#include <cstdint>
#include <random>
#include <utility>

#include "absl/strings/str_format.h"
#include "store/replicated_store.h"

namespace frametree::store {

std::string NewIncarnation() {
  std::random_device device;
  const uint64_t id = (uint64_t{device()} << 32) ^ uint64_t { device() };
  return absl::StrFormat("%016x", id);
}

Store::Store(std::unique_ptr<LocalStore> local) : local_(std::move(local)) {}
Store::Store(std::unique_ptr<ReplicatedStore> replicated) : replicated_(std::move(replicated)) {}
Store::~Store() = default;

absl::StatusOr<PersistedState> Store::Load() {
  return local_ ? local_->Load() : replicated_->Load();
}

std::string Store::Describe() const {
  return local_ ? local_->Describe() : replicated_->Describe();
}

absl::Status Store::Close() { return local_ ? local_->Close() : absl::OkStatus(); }

}  // namespace frametree::store
