// One mirror stream (WatchTreeRequest.mirror) of a Mirror's follower, read by gRPC's callback
// threads. A live event small enough to apply at once is handled on the gRPC thread that
// received it, so that no thread of the mirror wakes per revision (a process following a busy
// server would otherwise pay a context switch for each). Snapshot parts and big events are
// handed to the follower's own thread, which handles them and then asks for the next event: a
// gRPC thread never waits on a long build. Either way events are handled one at a time, in
// order: the next read starts only when the event before it is done.
#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "client/call_context.h"
#include "client/mirror_view.h"
#include "frametree/core/status_macros.h"
#include "google/protobuf/arena.h"
#include "wire/grpc_status.h"
#include "wire/metadata.h"
#include "wire/time.h"

namespace frametree {
namespace {

// The most changes, and samples, that an event may carry to be handled on the gRPC thread that
// received it (a few tens of microseconds of work at most).
constexpr int kInlineChanges = 16;
constexpr int kInlineSamples = 256;

// Whether an event is cheap to apply: a few frames written or created. Deletions, departures
// from the view, re-parents and retypes may touch a whole subtree of the copy (a recursive
// delete, the depths below a moved frame): they go to the follower's thread, as big events do.
bool Small(const v1::WatchTreeEvent& event) {
  if (event.snapshot() || event.changes_size() > kInlineChanges) return false;
  int samples = 0;
  for (const v1::FrameChange& change : event.changes()) {
    switch (change.kind()) {
      case v1::FrameChange::KIND_CREATED:
      case v1::FrameChange::KIND_UPDATED:
        break;
      default:
        return false;
    }
    if (change.left_view()) return false;
    samples += change.history_size() + change.written_size();
  }
  return samples <= kInlineSamples;
}

}  // namespace

class Mirror::Follower::Stream final : public grpc::ClientReadReactor<v1::WatchTreeEvent> {
 public:
  Stream(Follower* follower, grpc::ClientContext* context, bool fresh)
      : follower_(follower), state_{context, fresh, /*synced=*/!fresh} {}

  // Starts the call and, on the calling thread, handles the events handed to it until the call
  // is done. Returns the call's status and the error that broke the stream off (OK if none).
  std::pair<grpc::Status, absl::Status> Run(v1::FrameTree::Stub& stub,
                                            const v1::WatchTreeRequest& request) {
    stub.async()->WatchTree(state_.context, &request, this);
    NextRead();
    StartCall();
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      wake_.wait(lock, [this] { return handed_over_ || done_; });
      if (done_) break;
      handed_over_ = false;
      lock.unlock();
      if (Handle()) NextRead();
      RemoveHold();  // (OnDone may run from here on)
      lock.lock();
    }
    // A call refused before any event (e.g. a resume past a restarted server's revision)
    // still carries the server's initial metadata: another incarnation means a fresh copy.
    if (!state_.checked && broke_.ok()) {
      broke_ = follower_->CheckIncarnation(*state_.context, state_.fresh);
    }
    return {status_, broke_};
  }

  void OnReadDone(bool ok) override {
    if (!ok) return;  // the stream ended: OnDone follows
    if (state_.synced && Small(*event_)) {
      if (Handle()) NextRead();
      return;
    }
    // With no read in flight the call could end (OnDone) before Run() starts the next one:
    // held until then.
    AddHold();
    {
      std::lock_guard<std::mutex> lock(mu_);
      handed_over_ = true;
    }
    wake_.notify_one();
  }

  void OnDone(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mu_);
    status_ = status;
    done_ = true;
    wake_.notify_one();  // under the lock: Run() may destroy this once it sees done_
  }

 private:
  // The next event, read into a message on arena_, reset first: a plain message reused for
  // every read would free and allocate each of its sub-messages again on every parse (they
  // have no presence bits to be cleared by), which costs more than parsing them; on the arena
  // they come from a few blocks, let go at once at the next reset.
  void NextRead() {
    arena_.Reset();
    event_ = google::protobuf::Arena::CreateMessage<v1::WatchTreeEvent>(&arena_);
    StartRead(event_);
  }

  static google::protobuf::ArenaOptions ArenaOn(char* block, size_t size) {
    google::protobuf::ArenaOptions options;
    options.initial_block = block;
    options.initial_block_size = size;
    return options;
  }

  // Handles event_; false (the call cancelled, broke_ set) when the stream must end.
  bool Handle() {
    // Events are handled one at a time already (one read in flight, ordered by gRPC); the
    // lock makes that plain where the follower's state passes between threads.
    std::lock_guard<std::mutex> lock(handle_mu_);
    absl::Status handled = follower_->HandleEvent(*event_, &state_);
    if (handled.ok()) return true;
    broke_ = std::move(handled);
    state_.context->TryCancel();
    return false;
  }

  Follower* const follower_;
  StreamState state_;                 // handle_mu_
  alignas(16) char block_[16 << 10];  // arena_'s first block
  google::protobuf::Arena arena_{ArenaOn(block_, sizeof(block_))};
  v1::WatchTreeEvent* event_ = nullptr;  // the read in flight's, then the event being handled
  absl::Status broke_;                   // handle_mu_ (read by Run() after OnDone)
  std::mutex handle_mu_;
  std::mutex mu_;
  std::condition_variable wake_;
  bool handed_over_ = false;  // mu_: event_ is for Run() to handle
  bool done_ = false;         // mu_
  grpc::Status status_;       // mu_
};

absl::Status Mirror::Follower::RunStream(bool fresh) {
  grpc::ClientContext context;
  client::Prepare(context, absl::InfiniteFuture(), client_.options().token);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return absl::CancelledError("mirror stopped");
    context_ = &context;
  }
  struct Unregister {
    Follower* f;
    ~Unregister() {
      std::lock_guard<std::mutex> lock(f->mu_);
      f->context_ = nullptr;
    }
  } unregister{this};

  const MirrorOptions& options = mirror_->options_;
  v1::WatchTreeRequest request;
  request.set_mirror(true);
  request.set_root(options.root);
  request.set_start_after_revision(fresh ? 0 : applied_);
  *request.mutable_keepalive_interval() =
      wire::ToDuration(absl::ToInt64Nanoseconds(options.keepalive));
  building_.clear();
  building_continues_ = false;
  if (fresh) roots_.clear();  // the snapshot's parts say them again

  Stream stream(this, &context, fresh);
  auto [finished, broke] = stream.Run(client_.stub(), request);
  if (!broke.ok()) {
    resync_ = true;  // the copy can no longer follow (or another history): take a fresh one
    return broke;
  }
  absl::Status status = wire::FromGrpcStatus(finished);
  if (!fresh) resync_ = NeedsFreshCopy(status);
  if (status.ok()) status = absl::UnavailableError("the server ended the stream");
  return status;
}

absl::Status Mirror::Follower::HandleEvent(const v1::WatchTreeEvent& event, StreamState* state) {
  if (!state->checked) {
    state->checked = true;
    FRAMETREE_RETURN_IF_ERROR(CheckIncarnation(*state->context, state->fresh));
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    server_revision_ = std::max({server_revision_, event.server_revision(), event.revision()});
    if (server_revision_ > applied_published_ && behind_since_ == absl::InfinitePast()) {
      behind_since_ = absl::Now();
    }
    largest_message_bytes_ =
        std::max(largest_message_bytes_, static_cast<int64_t>(event.ByteSizeLong()));
  }
  // A healthy stream that follows: the copy is current up to what it now applies (marked
  // before it is published, so that a reader woken by it is not told it is stale).
  if (state->synced) MarkFresh();
  if (event.snapshot()) {
    if (state->synced) return ProtocolError("a snapshot after the stream's start");
    FRAMETREE_RETURN_IF_ERROR(AddSnapshotPart(event));
    if (event.snapshot_complete()) {
      FRAMETREE_RETURN_IF_ERROR(SwapIn(event));
      state->synced = true;
    }
    return absl::OkStatus();
  }
  if (!state->synced) return ProtocolError("an event before the snapshot completed");
  if (event.progress()) {
    if (event.revision() > applied_) {
      applied_ = event.revision();
      PublishView(wire::FromTimestamp(event.commit_time()));
    }
    return absl::OkStatus();
  }
  return ApplyEvent(event);
}

absl::Status Mirror::Follower::CheckIncarnation(const grpc::ClientContext& context, bool fresh) {
  const auto& metadata = context.GetServerInitialMetadata();
  auto it = metadata.find(wire::kIncarnationMetadata);
  if (it == metadata.end()) return absl::OkStatus();  // a server without incarnations
  const std::string incarnation(it->second.data(), it->second.size());
  std::lock_guard<std::mutex> lock(mu_);
  if (!fresh && incarnation != incarnation_) {
    // Another tree (a memory store restarted, another store): revisions do not carry over.
    return absl::AbortedError(absl::StrCat("the server's incarnation changed from '", incarnation_,
                                           "' to '", incarnation, "': resyncing"));
  }
  // Another history's revisions say nothing of this one's: the newest revision heard of is
  // this server's from now on (a restarted memory store counts again from 0).
  if (incarnation != incarnation_) server_revision_ = 0;
  incarnation_ = incarnation;
  state_ = fresh ? (tree_ == nullptr ? MirrorStatus::State::kConnecting
                                     : MirrorStatus::State::kResyncing)
                 : MirrorStatus::State::kLive;
  return absl::OkStatus();
}

}  // namespace frametree
