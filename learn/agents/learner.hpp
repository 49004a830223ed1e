// The small interface the training loop (tools/train.cpp) drives, so that several learners share
// one loop, one replay, one checkpoint format and one evaluation: DrQ-v2 (learn::Agent, wrapped
// by DrqV2Learner) and DrQ (learn::DrqAgent, SAC with augmentation).
//
// A learner acts on stacked frames and proprioception, updates from the replay, and keeps all of
// its state that a checkpoint must hold in ParamStores (parameters and Adam moments, plus the
// step count each store's Adam has taken).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/nn/params.hpp"
#include "learn/replay/replay.hpp"

namespace hands::learn {

// What train.csv logs of the last update (trivially copyable: the checkpoint stores it raw).
struct LearnerMetrics {
  double critic_loss = 0, actor_loss = 0, q_mean = 0;
  double kl = 0;        // DrQ-v2 with VIB: the KL summed over VIB cameras
  double alpha = 0;     // DrQ: the temperature after the update
  double entropy = 0;   // DrQ: -mean log pi of the last actor step's samples
  // Whether this update stepped the actor (DrQ does every actor_every updates); when not,
  // actor_loss and entropy are not measured and a log keeps the previous ones.
  bool actor_step = true;
};

class Learner {
 public:
  virtual ~Learner() = default;
  virtual int num_cameras() const = 0;
  // As Agent::act: frames[(e * C + c) * F + f] env e's camera c frame f (3, H, W) uint8 (f = 0
  // oldest), proprio (n, F * P); eval acts deterministically; counter names the noise stream.
  virtual void act(float* actions, const uint8_t* const* frames, const float* proprio, int n,
                   int64_t step, bool eval, uint64_t counter) = 0;
  // One update; `step` is the agent step, `update_index` counts updates from 0 and names their
  // random streams.
  virtual LearnerMetrics update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) = 0;
  // DrQ-v2's scheduled exploration std at `step` (train.csv's std column); 0 for learners whose
  // std is an output of the policy.
  virtual float exploration_std(int64_t step) const = 0;
  // Every parameter store, in a fixed order, for checkpoints.
  virtual std::vector<ParamStore*> stores() = 0;
  virtual std::vector<std::string> store_names() const = 0;
  virtual double update_flops() const = 0;
};

// DrQ-v2 (learn::Agent) behind the interface; agent() gives the agent itself for what only it
// has (export / import of PyTorch parameters).
class DrqV2Learner final : public Learner {
 public:
  explicit DrqV2Learner(const AgentConfig& config) : agent_(std::make_unique<Agent>(config)) {}
  Agent& agent() { return *agent_; }
  int num_cameras() const override { return agent_->num_cameras(); }
  void act(float* actions, const uint8_t* const* frames, const float* proprio, int n, int64_t step,
           bool eval, uint64_t counter) override {
    agent_->act(actions, frames, proprio, n, step, eval, counter);
  }
  LearnerMetrics update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) override;
  float exploration_std(int64_t step) const override { return agent_->stddev(step); }
  std::vector<ParamStore*> stores() override { return agent_->stores(); }
  std::vector<std::string> store_names() const override { return agent_->store_names(); }
  double update_flops() const override { return agent_->update_flops(); }

 private:
  std::unique_ptr<Agent> agent_;
};

}  // namespace hands::learn
