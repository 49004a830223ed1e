// Aggregate statistics of a study, with rliable's conventions (Agarwal et al., NeurIPS 2021;
// google-research/rliable): IQM as scipy.stats.trim_mean(x, 0.25), percentile intervals from a
// stratified bootstrap, percentiles as numpy's default (linear interpolation).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace hands::stats {

// Every function below throws hands::Error on an empty input or a non-finite value.
double mean(const std::vector<double>& x);
// The middle value, or the mean of the two middle values for an even count.
double median(const std::vector<double>& x);
// Interquartile mean as rliable: drop int(0.25 n) = floor(n / 4) of the smallest and as many of
// the largest values, average the rest with equal weights (no fractional weighting of the
// boundary values, unlike the textbook IQM). n = 9 keeps 5 values, n = 18 keeps 10, n = 54 keeps 28.
double iqm(const std::vector<double>& x);
// Sample standard error of the mean, sqrt(var / n) with var = sum (x - mean)^2 / (n - 1); 0 for n = 1.
double standard_error(const std::vector<double>& x);
// numpy.percentile(x, q) with linear interpolation, q in [0, 100].
double percentile(std::vector<double> x, double q);

// What the bootstrap computes on the pooled values of one resample.
enum class Statistic { Mean, Median, Iqm };
double compute(Statistic s, const std::vector<double>& x);
const char* statistic_name(Statistic s);

// Strata (tasks) of units (runs, or single values); a unit carries one or more values that
// travel together when it is drawn.
using Unit = std::vector<double>;
using Stratum = std::vector<Unit>;

struct Interval {
  double lo = 0, hi = 0;
};

// Percentile stratified bootstrap: `reps` resamples, each drawing, in every stratum
// independently, as many units as the stratum has, uniformly with replacement; the statistic of
// the pooled values of the drawn units is one replicate, and the interval is the
// ((1 - level) / 2, (1 + level) / 2) percentiles of the replicates. The draws come from a
// Philox stream keyed by (seed, stream): the same inputs, seed and stream give the same interval.
Interval stratified_bootstrap(const std::vector<Stratum>& strata, Statistic statistic, int64_t reps,
                              double level, uint64_t seed, uint64_t stream);

// The replicates themselves (for tests and diagnostics), in draw order.
std::vector<double> bootstrap_replicates(const std::vector<Stratum>& strata, Statistic statistic,
                                         int64_t reps, uint64_t seed, uint64_t stream);

// The `k` largest values, largest first (all of them if there are fewer).
std::vector<double> top_k(std::vector<double> x, size_t k);

}  // namespace hands::stats
