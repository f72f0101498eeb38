// Protobuf's own log lines, rate-limited. Protobuf logs an ERROR line for every request whose
// string fields are not valid UTF-8 (before the request is refused), so one client could fill
// the server's log; at most one such line per 10 s goes out, with the count it stands for.
#ifndef FRAMETREE_SERVER_PROTOBUF_LOG_H_
#define FRAMETREE_SERVER_PROTOBUF_LOG_H_

namespace frametree::server {

// Routes protobuf's log through the server's (server/log.h), rate-limited. Call once, early.
void LimitProtobufLogs();

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_PROTOBUF_LOG_H_
