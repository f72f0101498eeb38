// A WebSocket server endpoint (websocketpp on standalone Asio) behind an interface of plain
// standard types: websocketpp 0.8's headers do not compile as C++20, so ws_endpoint.cc alone
// is built as C++17 and nothing else includes them. One thread runs every handler and every
// posted task, in order.
#ifndef FRAMETREE_WEB_GATEWAY_WS_ENDPOINT_H_
#define FRAMETREE_WEB_GATEWAY_WS_ENDPOINT_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace frametree::web {

class WsEndpoint {
 public:
  using ConnectionId = uint64_t;
  struct Handlers {
    std::function<void(ConnectionId)> on_open;
    std::function<void(ConnectionId, const std::string& text)> on_text;
    std::function<void(ConnectionId)> on_binary;  // a binary message (its payload unused)
    std::function<void(ConnectionId)> on_close;
    // Whether a handshake with this Origin header ("" when none) is accepted (unset: every
    // one); a refused one gets HTTP 403.
    std::function<bool(const std::string& origin)> accept_origin;
  };
  // Listens on host:port (0: a free port), accepting only handshakes that offer `subprotocol`
  // (selected in the answer; others get HTTP 400). "" in *error on success.
  static std::unique_ptr<WsEndpoint> Start(const std::string& host, int port,
                                           const std::string& subprotocol, Handlers handlers,
                                           std::string* error);
  ~WsEndpoint();  // closes every connection, stops the thread and joins it
  WsEndpoint(const WsEndpoint&) = delete;
  WsEndpoint& operator=(const WsEndpoint&) = delete;

  int port() const;
  // Runs `task` on the endpoint's thread (thread-safe).
  void Post(std::function<void()> task);
  // Endpoint thread only. A connection with more than `max_buffered` bytes unsent is closed
  // (a reader too slow for the stream) and the message dropped.
  void SendText(ConnectionId id, const std::string& text, std::size_t max_buffered);
  void SendBinary(ConnectionId id, const std::string& data, std::size_t max_buffered);
  // The largest client message accepted (a larger one closes the connection, 1009).
  static constexpr std::size_t kMaxMessageSize = 1u << 20;

  struct Impl;

 private:
  explicit WsEndpoint(std::unique_ptr<Impl> impl);
  void Send(ConnectionId id, const std::string& data, bool binary, std::size_t max_buffered);
  std::unique_ptr<Impl> impl_;
};

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_WS_ENDPOINT_H_
