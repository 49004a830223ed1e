// The study statistics on cases whose answers are known in closed form.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "core/stats.hpp"

namespace hands::stats {

TEST(Stats, IqmTrimsFloorOfAQuarterFromEachEndAsScipyTrimMean) {
  // n = 9: int(0.25 * 9) = 2 cut from each end, the middle 5 averaged with equal weights:
  // (0 + 1 + 2 + 3 + 100) / 5 = 21.2. The textbook IQM would weight the two boundary values
  // 0.75 each: (0.75 * 0 + 1 + 2 + 3 + 0.75 * 100) / 4.5 = 18.
  EXPECT_DOUBLE_EQ(iqm({100, 0, 3, 100, 0, 2, 1, 100, 0}), 21.2);
  // n = 6: cut 1 each end -> mean(2, 3, 4, 5).
  EXPECT_DOUBLE_EQ(iqm({60, 1, 2, 3, 4, 5}), 3.5);
  // n = 7: cut 1 -> mean(2..6) = 4 (the 1000 is gone).
  EXPECT_DOUBLE_EQ(iqm({1000, 2, 3, 4, 5, 6, -1000}), 4);
  // n = 3 and n = 1: int(0.75) = 0, nothing is cut.
  EXPECT_DOUBLE_EQ(iqm({0, 0, 3}), 1);
  EXPECT_DOUBLE_EQ(iqm({0.25}), 0.25);
  // n = 8 (a multiple of 4): cut 2 -> mean(3, 4, 5, 6).
  EXPECT_DOUBLE_EQ(iqm({1, 2, 3, 4, 5, 6, 7, 800}), 4.5);
  // n = 54 (6 tasks x 3 seeds x top-3) keeps 28: values 0..53 keep 13..40, mean 26.5; making
  // the 13 smallest and 13 largest extreme changes nothing.
  std::vector<double> v;
  for (int i = 0; i < 54; ++i) v.push_back(i < 13 ? -1e6 : i > 40 ? 1e6 : i);
  EXPECT_DOUBLE_EQ(iqm(v), 26.5);
  v[13] = -1e6;  // one more extreme value now falls inside the kept 28
  EXPECT_LT(iqm(v), -1000);
}

TEST(Stats, MeanMedianStandardErrorPercentile) {
  EXPECT_DOUBLE_EQ(mean({1, 2, 3, 6}), 3);
  EXPECT_DOUBLE_EQ(median({5, 1, 3}), 3);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
  EXPECT_NEAR(standard_error({1, 2, 3, 4}), std::sqrt(5.0 / 3.0 / 4.0), 1e-15);
  EXPECT_DOUBLE_EQ(standard_error({7}), 0);
  // numpy.percentile([1, 2, 3, 4], q): position q/100 * 3, linear between neighbours.
  EXPECT_DOUBLE_EQ(percentile({4, 3, 2, 1}, 25), 1.75);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 97.5), 3.925);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 0), 1);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 100), 4);
  EXPECT_THROW(mean({}), Error);
  EXPECT_THROW(iqm({1, std::nan("")}), Error);
  EXPECT_THROW(percentile({1}, 101), Error);
}

TEST(Stats, TopK) {
  EXPECT_EQ(top_k({0.1, 0.9, 0.5, 0.7}, 3), (std::vector<double>{0.9, 0.7, 0.5}));
  EXPECT_EQ(top_k({0.1, 0.9}, 3), (std::vector<double>{0.9, 0.1}));
}

namespace {
Stratum units(const std::vector<double>& values) {
  Stratum s;
  for (double v : values) s.push_back({v});
  return s;
}
}  // namespace

TEST(Bootstrap, AllEqualValuesGiveAZeroWidthInterval) {
  const Interval ci = stratified_bootstrap({units({0.4, 0.4, 0.4}), units({0.4, 0.4})}, Statistic::Iqm, 2000,
                                           0.95, 1, 0);
  EXPECT_DOUBLE_EQ(ci.lo, 0.4);
  EXPECT_DOUBLE_EQ(ci.hi, 0.4);
}

TEST(Bootstrap, TwoPointMeanIsBinomial) {
  // One stratum of 10 units, five 0 and five 1: a resample's mean is K/10 with K ~ Binomial(10, 1/2).
  // P(K <= 1) = 11/1024 = 0.0107 and P(K <= 2) = 56/1024 = 0.0547 straddle 0.025 far apart
  // (at 50 000 draws, ~23 and ~50 draws of standard deviation against a margin of ~700), so
  // the 2.5 % percentile is exactly 0.2; by symmetry the 97.5 % one is exactly 0.8.
  const Stratum s = units({0, 1, 0, 1, 0, 1, 0, 1, 0, 1});
  const Interval ci = stratified_bootstrap({s}, Statistic::Mean, 50000, 0.95, 7, 0);
  EXPECT_DOUBLE_EQ(ci.lo, 0.2);
  EXPECT_DOUBLE_EQ(ci.hi, 0.8);
  // The replicates' moments: mean 1/2, variance p (1 - p) / n = 0.025.
  const auto rep = bootstrap_replicates({s}, Statistic::Mean, 50000, 7, 0);
  double m = 0, v = 0;
  for (double r : rep) m += r;
  m /= double(rep.size());
  for (double r : rep) v += (r - m) * (r - m);
  v /= double(rep.size() - 1);
  EXPECT_NEAR(m, 0.5, 0.003);  // ~4 standard errors (0.158 / sqrt(50000) = 0.0007)
  EXPECT_NEAR(v, 0.025, 0.001);
  // Two such strata: K ~ Binomial(20, 1/2); P(K <= 5) = 0.0207, P(K <= 6) = 0.0577,
  // P(K <= 13) = 0.9423, P(K <= 14) = 0.9793 -> exactly [0.3, 0.7].
  const Interval two = stratified_bootstrap({s, s}, Statistic::Mean, 50000, 0.95, 7, 0);
  EXPECT_DOUBLE_EQ(two.lo, 0.3);
  EXPECT_DOUBLE_EQ(two.hi, 0.7);
}

TEST(Bootstrap, ResamplesWithinEachStratum) {
  // A task where every run scored 0 and a task where every run scored 1: resampling within
  // tasks always draws ten of each, so the pooled mean is exactly 0.5 in every replicate. A
  // bootstrap that pooled the tasks first would give Binomial(20, 1/2) / 20, i.e. [0.3, 0.7].
  const Interval ci = stratified_bootstrap({units(std::vector<double>(10, 0.0)), units(std::vector<double>(10, 1.0))},
                                           Statistic::Mean, 20000, 0.95, 3, 0);
  EXPECT_DOUBLE_EQ(ci.lo, 0.5);
  EXPECT_DOUBLE_EQ(ci.hi, 0.5);
}

TEST(Bootstrap, AUnitsValuesTravelTogether) {
  // Runs carrying the values {0, 1} each: any resample of runs has mean exactly 0.5. The same
  // values as separate units give the binomial interval.
  const Stratum runs(10, Unit{0, 1});
  const Interval together = stratified_bootstrap({runs}, Statistic::Mean, 20000, 0.95, 3, 0);
  EXPECT_DOUBLE_EQ(together.lo, 0.5);
  EXPECT_DOUBLE_EQ(together.hi, 0.5);
  std::vector<double> flat;
  for (int i = 0; i < 10; ++i) flat.insert(flat.end(), {0.0, 1.0});
  const Interval apart = stratified_bootstrap({units(flat)}, Statistic::Mean, 20000, 0.95, 3, 0);
  EXPECT_LT(apart.lo, 0.4);
  EXPECT_GT(apart.hi, 0.6);
}

TEST(Bootstrap, SameSeedSameIntervalOtherSeedOtherInterval) {
  std::vector<Stratum> strata(3);
  for (int t = 0; t < 3; ++t) {
    for (int r = 0; r < 4; ++r) strata[t].push_back({std::sqrt(double(7 * t + 3 * r + 1)) / 6.0});
  }
  const Interval a = stratified_bootstrap(strata, Statistic::Iqm, 5000, 0.95, 11, 2);
  const Interval b = stratified_bootstrap(strata, Statistic::Iqm, 5000, 0.95, 11, 2);
  EXPECT_EQ(a.lo, b.lo);
  EXPECT_EQ(a.hi, b.hi);
  const Interval c = stratified_bootstrap(strata, Statistic::Iqm, 5000, 0.95, 12, 2);
  const Interval d = stratified_bootstrap(strata, Statistic::Iqm, 5000, 0.95, 11, 3);
  EXPECT_TRUE(a.lo != c.lo || a.hi != c.hi);
  EXPECT_TRUE(a.lo != d.lo || a.hi != d.hi);
  // And the interval brackets the point estimate of the data.
  std::vector<double> all;
  for (const auto& s : strata) {
    for (const auto& u : s) all.push_back(u[0]);
  }
  EXPECT_LE(a.lo, iqm(all));
  EXPECT_GE(a.hi, iqm(all));
}

TEST(Bootstrap, BadInputIsAnError) {
  EXPECT_THROW(stratified_bootstrap({}, Statistic::Iqm, 10, 0.95, 1, 0), Error);
  EXPECT_THROW(stratified_bootstrap({Stratum{}}, Statistic::Iqm, 10, 0.95, 1, 0), Error);
  EXPECT_THROW(stratified_bootstrap({units({1})}, Statistic::Iqm, 0, 0.95, 1, 0), Error);
  EXPECT_THROW(stratified_bootstrap({units({1})}, Statistic::Iqm, 10, 1.0, 1, 0), Error);
}

}  // namespace hands::stats
