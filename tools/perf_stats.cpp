#include "tools/perf_stats.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

namespace hands::tools::perf {

double median(std::vector<double> v) {
  if (v.empty()) throw std::invalid_argument("median of no values");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

namespace {

// counts[u] = number of arrangements of m x-values and n y-values (no ties) with U = u, for
// u = 0..m*n: N(u; m, n) = N(u - n; m - 1, n) (largest value an x: it beats all n y) +
// N(u; m, n - 1) (largest a y: it beats nothing). Doubles: C(40, 20) ~ 1.4e11 is exact in them.
std::vector<double> u_counts(int m, int n) {
  // row[j] holds the counts for (i, j) as i grows; start with i = 0: one arrangement, U = 0.
  std::vector<std::vector<double>> row(static_cast<size_t>(n) + 1, std::vector<double>{1.0});
  for (int i = 1; i <= m; ++i) {
    std::vector<std::vector<double>> next(static_cast<size_t>(n) + 1);
    next[0] = {1.0};  // (i, 0): U = 0
    for (int j = 1; j <= n; ++j) {
      std::vector<double> c(static_cast<size_t>(i) * j + 1, 0.0);
      const auto& a = row[static_cast<size_t>(j)];      // (i - 1, j), shifted by j
      const auto& b = next[static_cast<size_t>(j) - 1];  // (i, j - 1)
      for (size_t u = 0; u < a.size(); ++u) c[u + static_cast<size_t>(j)] += a[u];
      for (size_t u = 0; u < b.size(); ++u) c[u] += b[u];
      next[static_cast<size_t>(j)] = std::move(c);
    }
    row = std::move(next);
  }
  return row[static_cast<size_t>(n)];
}

}  // namespace

double min_p(int m, int n) {
  // 2 / C(m + n, m), computed as a product to stay finite.
  double c = 1.0;
  for (int k = 1; k <= std::min(m, n); ++k) c = c * (std::max(m, n) + k) / k;
  return std::min(1.0, 2.0 / c);
}

UTest mann_whitney(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.empty() || y.empty()) throw std::invalid_argument("U test needs at least one value per sample");
  const size_t m = x.size(), n = y.size(), total = m + n;
  std::vector<std::pair<double, int>> all;  // (value, 0 for x / 1 for y)
  all.reserve(total);
  for (double v : x) all.emplace_back(v, 0);
  for (double v : y) all.emplace_back(v, 1);
  for (const auto& a : all) {
    if (!std::isfinite(a.first)) throw std::invalid_argument("U test on a value that is not finite");
  }
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  double rank_sum_x = 0, tie_term = 0;
  bool ties = false;
  for (size_t i = 0; i < total;) {
    size_t j = i;
    while (j < total && all[j].first == all[i].first) ++j;
    const double t = static_cast<double>(j - i);
    const double midrank = 0.5 * static_cast<double>(i + 1 + j);  // ranks i+1 .. j
    for (size_t k = i; k < j; ++k) {
      if (all[k].second == 0) rank_sum_x += midrank;
    }
    if (t > 1) {
      ties = true;
      tie_term += t * t * t - t;
    }
    i = j;
  }
  const double dm = static_cast<double>(m), dn = static_cast<double>(n), dt = static_cast<double>(total);
  UTest r;
  r.u = rank_sum_x - dm * (dm + 1) / 2;
  if (!ties && m <= kExactMax && n <= kExactMax) {
    const std::vector<double> counts = u_counts(static_cast<int>(m), static_cast<int>(n));
    const double all_count = std::accumulate(counts.begin(), counts.end(), 0.0);
    const double low = std::min(r.u, dm * dn - r.u);  // the distribution is symmetric
    double tail = 0;
    for (size_t u = 0; u < counts.size() && static_cast<double>(u) <= low; ++u) tail += counts[u];
    r.p = std::min(1.0, 2.0 * tail / all_count);
    r.exact = true;
    return r;
  }
  const double mu = dm * dn / 2;
  const double var = dm * dn / 12 * ((dt + 1) - tie_term / (dt * (dt - 1)));
  if (var <= 0) {  // every value tied: no evidence of a difference
    r.p = 1;
    return r;
  }
  const double z = std::max(0.0, std::abs(r.u - mu) - 0.5) / std::sqrt(var);
  r.p = std::min(1.0, std::erfc(z / std::sqrt(2.0)));
  return r;
}

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::regression: return "REGRESSION";
    case Verdict::improvement: return "improvement";
    case Verdict::same: break;
  }
  return "same";
}

Verdict decide(double p, double relative_change, double alpha, double threshold) {
  if (!(p < alpha)) return Verdict::same;
  if (relative_change < -threshold) return Verdict::regression;
  if (relative_change > threshold) return Verdict::improvement;
  return Verdict::same;
}

}  // namespace hands::tools::perf
