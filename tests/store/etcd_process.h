// A throwaway etcd member for tests: a fresh data dir, free loopback ports, a unique cluster
// token; started with fork/exec, ended by its own pid (SIGKILL) in the destructor.
#ifndef FRAMETREE_TESTS_STORE_ETCD_PROCESS_H_
#define FRAMETREE_TESTS_STORE_ETCD_PROCESS_H_

#include <arpa/inet.h>
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "etcd/rpc.grpc.pb.h"
#include "tests/testing/free_port.h"

namespace frametree::testing {

class EtcdProcess {
 public:
  EtcdProcess() {
    char tmpl[] = "/tmp/frametree-etcd-test-XXXXXX";
    dir_ = mkdtemp(tmpl);
    client_port_ = FreeLoopbackPort();
    peer_port_ = FreeLoopbackPort();
    const std::string client = absl::StrCat("http://127.0.0.1:", client_port_);
    const std::string peer = absl::StrCat("http://127.0.0.1:", peer_port_);
    std::vector<std::string> args = {
        "/usr/bin/etcd",
        "--name=m0",
        "--data-dir=" + dir_ + "/data",
        "--listen-client-urls=" + client,
        "--advertise-client-urls=" + client,
        "--listen-peer-urls=" + peer,
        "--initial-advertise-peer-urls=" + peer,
        "--initial-cluster=m0=" + peer,
        absl::StrCat("--initial-cluster-token=ft-test-", getpid(), "-", client_port_),
    };
    pid_ = fork();
    if (pid_ == 0) {
      // Dies with the test process, even when the test crashes before its destructor runs.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      int log = open((dir_ + "/etcd.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(log, 1);
      dup2(log, 2);
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    auto stub = etcdserverpb::Maintenance::NewStub(
        grpc::CreateChannel(endpoint(), grpc::InsecureChannelCredentials()));
    const absl::Time deadline = absl::Now() + absl::Seconds(20);
    while (absl::Now() < deadline) {
      grpc::ClientContext ctx;
      ctx.set_deadline(absl::ToChronoTime(absl::Now() + absl::Milliseconds(300)));
      etcdserverpb::StatusResponse resp;
      if (stub->Status(&ctx, etcdserverpb::StatusRequest(), &resp).ok() && resp.leader() != 0) {
        ready_ = true;
        break;
      }
      absl::SleepFor(absl::Milliseconds(100));
    }
  }
  ~EtcdProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  bool ready() const { return ready_; }
  int client_port() const { return client_port_; }
  std::string endpoint() const { return absl::StrCat("127.0.0.1:", client_port_); }

 private:
  std::string dir_;
  int client_port_ = 0;
  int peer_port_ = 0;
  pid_t pid_ = -1;
  bool ready_ = false;
};

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_STORE_ETCD_PROCESS_H_
