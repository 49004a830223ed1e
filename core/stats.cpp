#include "core/stats.hpp"

#include <algorithm>
#include <cmath>
#include <functional>

#include "core/error.hpp"
#include "core/rng.hpp"

namespace hands::stats {

namespace {

void check(const std::vector<double>& x, const char* what) {
  if (x.empty()) throw Error(std::string(what) + " of no values");
  for (double v : x) {
    if (!std::isfinite(v)) throw Error(std::string(what) + " of a non-finite value");
  }
}

// The same sums in the same order whatever the caller: plain left-to-right accumulation.
double sum(const double* b, const double* e) {
  double s = 0;
  for (; b != e; ++b) s += *b;
  return s;
}

double iqm_sorted_in_place(std::vector<double>& x) {
  const size_t n = x.size();
  const size_t cut = n / 4;  // int(0.25 * n) for n >= 0
  std::sort(x.begin(), x.end());
  return sum(x.data() + cut, x.data() + n - cut) / double(n - 2 * cut);
}

double median_in_place(std::vector<double>& x) {
  const size_t n = x.size(), mid = n / 2;
  std::nth_element(x.begin(), x.begin() + mid, x.end());
  const double hi = x[mid];
  if (n % 2 == 1) return hi;
  const double lo = *std::max_element(x.begin(), x.begin() + mid);
  return 0.5 * (lo + hi);
}

}  // namespace

double mean(const std::vector<double>& x) {
  check(x, "mean");
  return sum(x.data(), x.data() + x.size()) / double(x.size());
}

double median(const std::vector<double>& x) {
  check(x, "median");
  std::vector<double> c(x);
  return median_in_place(c);
}

double iqm(const std::vector<double>& x) {
  check(x, "IQM");
  std::vector<double> c(x);
  return iqm_sorted_in_place(c);
}

double standard_error(const std::vector<double>& x) {
  check(x, "standard error");
  if (x.size() < 2) return 0;
  const double m = mean(x);
  double ss = 0;
  for (double v : x) ss += (v - m) * (v - m);
  return std::sqrt(ss / double(x.size() - 1) / double(x.size()));
}

double percentile(std::vector<double> x, double q) {
  check(x, "percentile");
  if (!(q >= 0 && q <= 100)) throw Error("percentile: q=" + std::to_string(q) + " outside [0, 100]");
  std::sort(x.begin(), x.end());
  // numpy's default ("linear"): position q/100 * (n - 1) between the order statistics.
  const double pos = q / 100.0 * double(x.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  if (i + 1 >= x.size()) return x.back();
  const double frac = pos - double(i);
  return x[i] + frac * (x[i + 1] - x[i]);
}

double compute(Statistic s, const std::vector<double>& x) {
  switch (s) {
    case Statistic::Mean: return mean(x);
    case Statistic::Median: return median(x);
    case Statistic::Iqm: return iqm(x);
  }
  throw Error("unknown statistic");
}

const char* statistic_name(Statistic s) {
  switch (s) {
    case Statistic::Mean: return "mean";
    case Statistic::Median: return "median";
    case Statistic::Iqm: return "IQM";
  }
  return "?";
}

std::vector<double> bootstrap_replicates(const std::vector<Stratum>& strata, Statistic statistic,
                                         int64_t reps, uint64_t seed, uint64_t stream) {
  if (reps < 1) throw Error("bootstrap: reps=" + std::to_string(reps) + " must be at least 1");
  if (strata.empty()) throw Error("bootstrap: no strata");
  size_t pooled = 0;
  for (const Stratum& s : strata) {
    if (s.empty()) throw Error("bootstrap: a stratum has no units");
    for (const Unit& u : s) {
      if (u.empty()) throw Error("bootstrap: a unit has no values");
      check(u, "bootstrap");
    }
  }
  Rng rng(seed, stream);
  std::vector<double> out(static_cast<size_t>(reps)), values;
  for (int64_t r = 0; r < reps; ++r) {
    values.clear();
    for (const Stratum& s : strata) {
      const uint32_t n = static_cast<uint32_t>(s.size());
      for (uint32_t j = 0; j < n; ++j) {
        const Unit& u = s[rng.below(n)];
        values.insert(values.end(), u.begin(), u.end());
      }
    }
    pooled = values.size();
    out[static_cast<size_t>(r)] = statistic == Statistic::Iqm      ? iqm_sorted_in_place(values)
                                  : statistic == Statistic::Median ? median_in_place(values)
                                                                   : sum(values.data(), values.data() + pooled) /
                                                                         double(pooled);
  }
  return out;
}

Interval stratified_bootstrap(const std::vector<Stratum>& strata, Statistic statistic, int64_t reps,
                              double level, uint64_t seed, uint64_t stream) {
  if (!(level > 0 && level < 1)) throw Error("bootstrap: level=" + std::to_string(level) + " outside (0, 1)");
  const std::vector<double> rep = bootstrap_replicates(strata, statistic, reps, seed, stream);
  return {percentile(rep, 50.0 * (1 - level)), percentile(rep, 50.0 * (1 + level))};
}

std::vector<double> top_k(std::vector<double> x, size_t k) {
  std::sort(x.begin(), x.end(), std::greater<double>());
  if (x.size() > k) x.resize(k);
  return x;
}

}  // namespace hands::stats
