// A loopback TCP proxy for client and store tests: the client talks to the proxy, the proxy to a
// server whose port the test may switch.
// - DropAll() cuts every open connection (a network failure, or a stream shut down while the
//   server keeps running).
// - SetBackend() points new connections at another server (a restarted one). A connection whose
//   backend refuses is closed at once, which the client sees as UNAVAILABLE.
// - Freeze() stops forwarding bytes either way without closing anything (a partition without a
//   reset, as a dead switch or a stopped VM looks to the peers); Thaw() resumes, and the bytes
//   that arrived meanwhile go through; Drained() tells when they all have.
#ifndef FRAMETREE_TESTS_TESTING_TCP_PROXY_H_
#define FRAMETREE_TESTS_TESTING_TCP_PROXY_H_

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"

namespace frametree::testing {

class TcpProxy {
 public:
  explicit TcpProxy(int backend_port) : backend_port_(backend_port) {
    listen_fd_ = socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    sockaddr_in addr = Loopback(0);
    bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
    listen(listen_fd_, 64);
    socklen_t len = sizeof(addr);
    getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    accept_thread_ = std::thread([this] { AcceptLoop(); });
  }

  ~TcpProxy() {
    stop_ = true;
    accept_thread_.join();
    DropAll();
    absl::MutexLock lock(&mu_);
    for (auto& c : conns_) {
      c->thread.join();
      close(c->client_fd);
      close(c->server_fd);
    }
    close(listen_fd_);
  }

  int port() const { return port_; }
  void SetBackend(int port) { backend_port_ = port; }
  // Closes every open connection, both ways.
  void DropAll() {
    absl::MutexLock lock(&mu_);
    for (auto& c : conns_) {
      shutdown(c->client_fd, SHUT_RDWR);
      shutdown(c->server_fd, SHUT_RDWR);
    }
  }
  int accepted() const { return accepted_.load(); }
  void Freeze() { frozen_ = true; }
  void Thaw() { frozen_ = false; }
  // True when no byte waits in any connection's sockets to be forwarded (after Thaw(): the
  // bytes held back have all been passed on).
  bool Drained() {
    absl::MutexLock lock(&mu_);
    for (const auto& c : conns_) {
      // A connection whose pump ended (a side closed) forwards nothing more: bytes left in its
      // sockets are for no one.
      if (c->done.load()) continue;
      for (int fd : {c->client_fd, c->server_fd}) {
        int pending = 0;
        if (ioctl(fd, FIONREAD, &pending) == 0 && pending > 0) return false;
      }
    }
    return true;
  }

 private:
  struct Conn {
    int client_fd = -1;
    int server_fd = -1;
    std::atomic<bool> done{false};  // Pump returned
    std::thread thread;
  };

  static sockaddr_in Loopback(int port) {
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return addr;
  }

  void AcceptLoop() {
    while (!stop_) {
      pollfd p{listen_fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const int client_fd = accept(listen_fd_, nullptr, nullptr);
      if (client_fd < 0) continue;
      ++accepted_;
      const int server_fd = socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in addr = Loopback(backend_port_.load());
      if (connect(server_fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
        close(server_fd);
        close(client_fd);
        continue;
      }
      // Listed before its first byte is forwarded: a DropAll() made once the client has been
      // answered through this connection always finds it (it once ran between the two).
      absl::MutexLock lock(&mu_);
      auto& conn = conns_.emplace_back(std::make_unique<Conn>());
      conn->client_fd = client_fd;
      conn->server_fd = server_fd;
      Conn* c = conn.get();
      conn->thread = std::thread([this, c] {
        Pump(c->client_fd, c->server_fd);
        c->done = true;
      });
    }
  }

  // Copies bytes both ways until either side closes or the proxy stops; then shuts both down.
  // The descriptors are closed only by the destructor, so DropAll() never touches a reused
  // descriptor number. While frozen it reads nothing: new bytes wait in the sockets.
  void Pump(int a, int b) {
    char buffer[16384];
    bool open = true;
    while (open && !stop_) {
      if (frozen_) {
        usleep(10000);
        continue;
      }
      pollfd fds[2] = {{a, POLLIN, 0}, {b, POLLIN, 0}};
      const int ready = poll(fds, 2, 20);
      if (ready < 0) break;
      if (ready == 0 || frozen_) continue;  // bytes that came after Freeze() stay
      for (int i = 0; i < 2 && open; ++i) {
        if (fds[i].revents == 0) continue;
        const ssize_t n = read(fds[i].fd, buffer, sizeof(buffer));
        if (n <= 0) {
          open = false;
          break;
        }
        for (ssize_t done = 0; done < n;) {
          // MSG_NOSIGNAL: a peer that closed must not kill the test with SIGPIPE.
          const ssize_t w =
              send(fds[1 - i].fd, buffer + done, static_cast<size_t>(n - done), MSG_NOSIGNAL);
          if (w <= 0) {
            open = false;
            break;
          }
          done += w;
        }
      }
    }
    shutdown(a, SHUT_RDWR);
    shutdown(b, SHUT_RDWR);
  }

  std::atomic<int> backend_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<bool> frozen_{false};
  std::atomic<int> accepted_{0};
  std::thread accept_thread_;
  absl::Mutex mu_;
  std::vector<std::unique_ptr<Conn>> conns_ ABSL_GUARDED_BY(mu_);
};

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_TESTING_TCP_PROXY_H_
