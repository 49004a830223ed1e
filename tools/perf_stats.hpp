// The statistics of the performance gate (`hands perf compare`): medians, the two-sided
// Mann-Whitney U test and the verdict rule.
//
// U test: midranks for ties. p is exact (the null distribution of U enumerated by the recursion
// N(u; m, n) = N(u - n; m - 1, n) + N(u; m, n - 1)) when neither sample has more than
// kExactMax values and there are no ties; otherwise the normal approximation with the tie
// correction of the variance and a continuity correction of 0.5. Google Benchmark's compare.py
// calls scipy.stats.mannwhitneyu(alternative="two-sided"), whose default ("auto") is exact only
// below 8 values per side without ties and otherwise exactly this normal approximation; both
// give the same p to ~1e-2 at n = 9 and converge beyond, so the choice matters only at the
// threshold, where exact is the better answer.
#pragma once
#include <string>
#include <vector>

namespace hands::tools::perf {

inline constexpr int kExactMax = 20;

double median(std::vector<double> v);

struct UTest {
  double u = 0;        // U of the first sample: pairs (x, y) with x > y, ties counting 1/2
  double p = 1;        // two-sided p-value
  bool exact = false;  // exact enumeration (else normal approximation)
};

// Two-sided Mann-Whitney U test of x against y (each at least 1 value).
UTest mann_whitney(const std::vector<double>& x, const std::vector<double>& y);

// The smallest two-sided p the test can give with samples of sizes m and n (no ties): 2 / C(m+n, m).
double min_p(int m, int n);

enum class Verdict { same, regression, improvement };
const char* verdict_name(Verdict v);

// The rule: a regression only if the U test is significant (p < alpha) AND the candidate's median
// is slower than the base's by more than `threshold` (relative change < -threshold; every figure is
// a rate, higher is better); an improvement symmetrically; otherwise the same.
Verdict decide(double p, double relative_change, double alpha, double threshold);

}  // namespace hands::tools::perf
