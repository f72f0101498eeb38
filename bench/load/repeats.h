// Repeated runs of a service side and its baseline, taken in turn so that a noisy neighbour
// hits both alike, and the row that reports them side by side.
#ifndef FRAMETREE_BENCH_LOAD_REPEATS_H_
#define FRAMETREE_BENCH_LOAD_REPEATS_H_

#include <functional>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "bench/load/stats.h"

namespace frametree::load {

// Runs each of `sides` --repeats times (at least once), once each a repeat; a null side is not
// run. With `alternate`, repeat r starts at the (r mod n)th of the n sides that run and goes
// round, so that no side always goes first. Returns each side's runs, in run order.
std::vector<std::vector<json>> InTurn(const std::vector<std::function<json()>>& sides,
                                      bool alternate);

// InTurn of two sides: with `alternate`, odd repeats run `b` first.
std::pair<std::vector<json>, std::vector<json>> Alternately(const std::function<json()>& a,
                                                            const std::function<json()>& b,
                                                            bool alternate);

// Runs the service and its echo baseline alternately --repeats times. The ratio is the median
// of the repeats' own ratios (each compares two runs a second apart); "service" and "echo" are
// each side's run with the median `field`. With `alternate`, odd repeats run the baseline first.
json Paired(const std::function<json()>& service, const std::function<json()>& echo,
            const char* field, const std::string& baseline, bool alternate = false);

// One Paired row of calls/s per in-flight count: `ours(n)` beside `baseline(n)`.
json InFlightRows(const char* label, std::initializer_list<int> in_flights,
                  const std::function<json(int)>& ours, const std::function<json(int)>& baseline,
                  const std::string& baseline_name, bool alternate = false);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_REPEATS_H_
