// The echo server (frametree-load --role=echo_server), the transport baseline of every
// workload: frametree-server's gRPC settings and its watch fan-out (server/watch_hub.h), none
// of its work. Listens on a free loopback port, prints "PORT n", and serves until stdin closes.
#ifndef FRAMETREE_BENCH_LOAD_ECHO_SERVER_H_
#define FRAMETREE_BENCH_LOAD_ECHO_SERVER_H_

#include <string>

namespace frametree::load {

// `fanout_threads`: as frametree-server's --watch_fanout_threads. `log_dir`: where Append(sync)
// keeps its log file (empty: Append(sync) fails with FAILED_PRECONDITION). Returns the exit code.
int RunEchoServer(int fanout_threads, const std::string& log_dir);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_ECHO_SERVER_H_
