// Event streams of the page's HTTP API (Server-Sent Events): a bounded queue per open stream,
// and a hub that hands each event to every open stream.
#ifndef FRAMETREE_WEB_GATEWAY_HTTP_STREAMS_H_
#define FRAMETREE_WEB_GATEWAY_HTTP_STREAMS_H_

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace frametree::web {

// The events of one stream, oldest first. A reader that falls more than `limit` events behind
// loses the oldest ones and is told so ("lost" is set; the page then reloads the tree).
class EventQueue {
 public:
  explicit EventQueue(std::size_t limit = 1024) : limit_(limit) {}
  void Push(std::string event);
  // Waits up to `timeout` for events; returns them all (empty on timeout). *lost says whether
  // events were dropped since the last call.
  std::vector<std::string> Pop(std::chrono::milliseconds timeout, bool* lost);

 private:
  const std::size_t limit_;
  std::mutex mu_;
  std::condition_variable ready_;
  std::deque<std::string> events_;
  bool lost_ = false;
};

class EventHub {
 public:
  std::shared_ptr<EventQueue> Subscribe();
  void Broadcast(const std::string& event);
  std::size_t streams();

 private:
  std::mutex mu_;
  std::vector<std::weak_ptr<EventQueue>> queues_;
};

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_HTTP_STREAMS_H_
