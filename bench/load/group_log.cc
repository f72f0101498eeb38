#include "bench/load/group_log.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace frametree::load {

std::unique_ptr<GroupLog> GroupLog::Open(const std::string& dir) {
  std::string path = dir + "/frametree-load-echo-log.XXXXXX";
  const int fd = mkstemp(path.data());
  if (fd < 0) {
    std::fprintf(stderr, "echo server: cannot make a log file in %s: %s\n", dir.c_str(),
                 std::strerror(errno));
    return nullptr;
  }
  unlink(path.c_str());
  const std::string zeros(1 << 20, '\0');
  for (off_t at = 0; at < kRingBytes; at += static_cast<off_t>(zeros.size())) {
    if (pwrite(fd, zeros.data(), zeros.size(), at) != static_cast<ssize_t>(zeros.size())) {
      std::fprintf(stderr, "echo server: cannot fill the log file: %s\n", std::strerror(errno));
      close(fd);
      return nullptr;
    }
  }
  if (fsync(fd) != 0) {
    std::fprintf(stderr, "echo server: cannot sync the log file: %s\n", std::strerror(errno));
    close(fd);
    return nullptr;
  }
  return std::unique_ptr<GroupLog>(new GroupLog(fd));
}

GroupLog::~GroupLog() {
  close(fd_);
  if (groups_ > 0) {
    std::fprintf(stderr, "echo server: %lld Append(sync) calls in %lld fdatasyncs (%.1f a group)\n",
                 static_cast<long long>(calls_), static_cast<long long>(groups_),
                 static_cast<double>(calls_) / static_cast<double>(groups_));
  }
}

void GroupLog::Submit(const std::string& payload, grpc::ServerUnaryReactor* reactor) {
  std::unique_lock<std::mutex> lock(mu_);
  queue_.push_back({payload, reactor});
  if (leading_) return;  // the leader takes it into its next group
  leading_ = true;
  std::string buffer;
  while (!queue_.empty()) {
    std::vector<Call> group;
    group.swap(queue_);
    lock.unlock();
    buffer.clear();
    for (const Call& c : group) buffer += c.payload;
    const grpc::Status status = Write(buffer);
    ++groups_;
    calls_ += static_cast<int64_t>(group.size());
    for (Call& c : group) c.reactor->Finish(status);
    lock.lock();
  }
  leading_ = false;
}

grpc::Status GroupLog::Write(const std::string& bytes) {
  for (size_t done = 0; done < bytes.size();) {
    if (offset_ >= kRingBytes) offset_ = 0;
    const size_t n = std::min(bytes.size() - done, static_cast<size_t>(kRingBytes - offset_));
    const ssize_t w = pwrite(fd_, bytes.data() + done, n, offset_);
    if (w <= 0) return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::strerror(errno));
    done += static_cast<size_t>(w);
    offset_ += w;
  }
  if (fdatasync(fd_) != 0) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::strerror(errno));
  }
  return grpc::Status::OK;
}

}  // namespace frametree::load
