#include "web/gateway/http_streams.h"

#include <utility>

namespace frametree::web {

void EventQueue::Push(std::string event) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (events_.size() >= limit_) {
      events_.pop_front();
      lost_ = true;
    }
    events_.push_back(std::move(event));
  }
  ready_.notify_one();
}

std::vector<std::string> EventQueue::Pop(std::chrono::milliseconds timeout, bool* lost) {
  std::unique_lock<std::mutex> lock(mu_);
  ready_.wait_for(lock, timeout, [&] { return !events_.empty(); });
  std::vector<std::string> out(std::make_move_iterator(events_.begin()),
                               std::make_move_iterator(events_.end()));
  events_.clear();
  *lost = lost_;
  lost_ = false;
  return out;
}

std::shared_ptr<EventQueue> EventHub::Subscribe() {
  auto q = std::make_shared<EventQueue>();
  std::lock_guard<std::mutex> lock(mu_);
  queues_.push_back(q);
  return q;
}

void EventHub::Broadcast(const std::string& event) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = queues_.begin(); it != queues_.end();) {
    if (std::shared_ptr<EventQueue> q = it->lock()) {
      q->Push(event);
      ++it;
    } else {
      it = queues_.erase(it);
    }
  }
}

std::size_t EventHub::streams() {
  std::lock_guard<std::mutex> lock(mu_);
  return queues_.size();
}

}  // namespace frametree::web
