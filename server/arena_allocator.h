// A gRPC callback MessageAllocator that places a call's request and response on one protobuf
// Arena: the nested messages of a large request or response (LookupBatch: nine per lookup)
// are bump-allocated and freed at once when the call ends, instead of one malloc/free each.
//
// The arena's first block comes from a small pool of reused buffers: a fresh multi-megabyte
// allocation per call would cost page faults (glibc returns freed large blocks to the kernel),
// which the allocation saved would not pay for.
#ifndef FRAMETREE_SERVER_ARENA_ALLOCATOR_H_
#define FRAMETREE_SERVER_ARENA_ALLOCATOR_H_

#include <google/protobuf/arena.h>
#include <grpcpp/support/message_allocator.h>

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace frametree::server {

template <typename Request, typename Response>
class ArenaMessageAllocator final : public grpc::MessageAllocator<Request, Response> {
 public:
  // `block`: the size of each pooled first block, in bytes; at most `pooled` of them are kept
  // for reuse (more concurrent calls allocate their own and free them after the call).
  ArenaMessageAllocator(size_t block, size_t pooled) : block_(block), pooled_(pooled) {}

  grpc::MessageHolder<Request, Response>* AllocateMessages() override {
    std::unique_ptr<char[]> buffer;
    {
      absl::MutexLock lock(&mu_);
      if (!free_.empty()) {
        buffer = std::move(free_.back());
        free_.pop_back();
      }
    }
    if (buffer == nullptr) buffer.reset(new char[block_]);
    return new Holder(this, std::move(buffer));
  }

 private:
  class Holder final : public grpc::MessageHolder<Request, Response> {
   public:
    Holder(ArenaMessageAllocator* owner, std::unique_ptr<char[]> buffer)
        : owner_(owner), buffer_(std::move(buffer)) {
      google::protobuf::ArenaOptions options;
      options.initial_block = buffer_.get();
      options.initial_block_size = owner_->block_;
      options.max_block_size = owner_->block_;  // beyond the first block, if ever needed
      arena_.emplace(options);
      this->set_request(google::protobuf::Arena::CreateMessage<Request>(&*arena_));
      this->set_response(google::protobuf::Arena::CreateMessage<Response>(&*arena_));
    }
    void Release() override {
      arena_.reset();  // destroys the messages; the first block is ours again
      owner_->Recycle(std::move(buffer_));
      delete this;
    }

   private:
    ArenaMessageAllocator* const owner_;
    std::unique_ptr<char[]> buffer_;
    std::optional<google::protobuf::Arena> arena_;  // owns the request and the response
  };

  void Recycle(std::unique_ptr<char[]> buffer) {
    absl::MutexLock lock(&mu_);
    if (free_.size() < pooled_) free_.push_back(std::move(buffer));
  }

  const size_t block_;
  const size_t pooled_;
  absl::Mutex mu_;
  std::vector<std::unique_ptr<char[]>> free_ ABSL_GUARDED_BY(mu_);
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_ARENA_ALLOCATOR_H_
