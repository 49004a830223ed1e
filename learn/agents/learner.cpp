#include "learn/agents/learner.hpp"

namespace hands::learn {

LearnerMetrics DrqV2Learner::update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) {
  const UpdateMetrics m = agent_->update(replay, rng, step, update_index);
  LearnerMetrics out;
  out.critic_loss = m.critic_loss;
  out.actor_loss = m.actor_loss;
  out.q_mean = m.q_mean;
  out.kl = m.kl;
  return out;
}

}  // namespace hands::learn
