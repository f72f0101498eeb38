#include "bench/load/repeats.h"

#include <algorithm>
#include <cstddef>
#include <cstdio>

#include "bench/load/flags.h"

namespace frametree::load {

std::vector<std::vector<json>> InTurn(const std::vector<std::function<json()>>& sides,
                                      bool alternate) {
  std::vector<std::vector<json>> runs(sides.size());
  std::vector<size_t> live;
  for (size_t i = 0; i < sides.size(); ++i) {
    if (sides[i]) live.push_back(i);
  }
  for (int r = 0; r < std::max(1, absl::GetFlag(FLAGS_repeats)); ++r) {
    for (size_t k = 0; k < live.size(); ++k) {
      const size_t i = live[alternate ? (static_cast<size_t>(r) + k) % live.size() : k];
      runs[i].push_back(sides[i]());
    }
  }
  return runs;
}

std::pair<std::vector<json>, std::vector<json>> Alternately(const std::function<json()>& a,
                                                            const std::function<json()>& b,
                                                            bool alternate) {
  std::vector<std::vector<json>> runs = InTurn({a, b}, alternate);
  return {std::move(runs[0]), std::move(runs[1])};
}

json Paired(const std::function<json()>& service, const std::function<json()>& echo,
            const char* field, const std::string& baseline, bool alternate) {
  const auto [s, e] = Alternately(service, echo, alternate);
  const std::vector<double> ratios = RepeatRatios(s, e, field);
  const json each = ratios;
  const json ratio = ratios.empty() ? json(nullptr) : json(MedianOf(ratios));
  return {{"service", MedianRun(s, field)},
          {"echo", MedianRun(e, field)},
          {"baseline", baseline},
          {"ratio_field", field},
          {"ratio", ratio},
          {"ratio_each_repeat", each},
          {"repeats", s.size()}};
}

json InFlightRows(const char* label, std::initializer_list<int> in_flights,
                  const std::function<json(int)>& ours, const std::function<json(int)>& baseline,
                  const std::string& baseline_name, bool alternate) {
  json rows = json::array();
  for (int in_flight : in_flights) {
    json row = Paired([&] { return ours(in_flight); }, [&] { return baseline(in_flight); },
                      "calls_per_s", baseline_name, alternate);
    row["in_flight"] = in_flight;
    std::fprintf(stderr, "%s in_flight=%d: %.0f/s vs baseline %.0f/s\n", label, in_flight,
                 row["service"]["calls_per_s"].get<double>(),
                 row["echo"]["calls_per_s"].get<double>());
    rows.push_back(row);
  }
  return rows;
}

}  // namespace frametree::load
