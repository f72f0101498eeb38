#include "server/run_lookup_batch.h"

#include "absl/strings/str_cat.h"
#include "server/errors.h"
#include "server/request_auth.h"
#include "wire/lookup.h"
#include "wire/run_lookup.h"

namespace frametree::server {

absl::Status CheckLookupBatch(const v1::LookupBatchRequest& request,
                              const wire::RequestLimits& limits) {
  if (request.lookups_size() <= limits.max_lookups_per_batch) return absl::OkStatus();
  return TooManyEntries("lookups", request.lookups_size(), limits.max_lookups_per_batch);
}

void RunLookupBatch(const Snapshot& snapshot, const Caller& caller,
                    const v1::LookupBatchRequest& request, v1::LookupBatchResponse* response) {
  response->set_revision(snapshot.revision());
  response->mutable_results()->Reserve(request.lookups_size());
  for (int i = 0; i < request.lookups_size(); ++i) {
    v1::LookupResult* out = response->add_results();
    absl::StatusOr<wire::LookupSpec> spec =
        wire::FromProto(request.lookups(i), absl::StrCat("lookups[", i, "]"));
    if (spec.ok()) {
      // A lookup the caller may not make is that entry's error, like any other.
      if (absl::Status s =
              CheckLookup(caller, request.lookups(i), absl::StrCat("lookups[", i, "]"));
          !s.ok()) {
        spec = s;
      }
    }
    absl::StatusOr<LookupResult> result =
        spec.ok() ? RunLookup(snapshot, *spec) : absl::StatusOr<LookupResult>(spec.status());
    if (result.ok()) {
      wire::ToProto(*result, out->mutable_response());
      RedactPath(caller, out->mutable_response());
    } else {
      // Only the lookup's own errors can name frames of its path.
      *out->mutable_error() =
          DetailOf(spec.ok() ? RedactError(caller, result.status()) : result.status());
    }
  }
}

}  // namespace frametree::server
