// The agent's parameters and one gathered update batch as .npy files in PyTorch's layout and
// naming, so an independent PyTorch implementation (tools/golden/drqv2_update.py) can load them,
// and so `hands train init=DIR` can start from parameters made elsewhere.
//
// A parameter directory holds one <name>.npy (float32) per tensor plus manifest.json (each file,
// its shape and dtype, and the agent config). Names follow a PyTorch module tree:
//   encoder_<cam>.convs.<2l>.weight (Cout, Cin, 3, 3), .bias (Cout)     (Sequential with ReLUs)
//   encoder_<cam>.trunk.0.weight (W, in), .bias; trunk.1.weight / .bias  (Linear, LayerNorm)
//   actor.policy.{0,2,4}.weight / .bias;  critic.Q1.{0,2,4}..., critic.Q2...; critic_target...
// <cam> is h, 3 or 3p (for 3'). Our encoder flattens channels-last (y, x, f); PyTorch flattens
// (f, y, x), so the trunk's input columns are permuted on the way out and back.
//
// A batch directory adds batch.json (step, update index, std, clip, seed) and the update's inputs:
//   batch.obs_<cam>.npy, batch.next_obs_<cam>.npy  (B, 3 F, H, W) uint8, augmented
//   batch.p_obs.npy, batch.p_next.npy (B, F * P); batch.action.npy (B, A); batch.reward.npy (B);
//   batch.discount.npy ()
//   noise.vib_obs_<cam>.npy, noise.vib_next_<cam>.npy (B, feature) for VIB cameras;
//   noise.target.npy, noise.actor.npy (B, A): the standard normals of the two policy samples.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "learn/agents/dac.hpp"
#include "learn/agents/drq.hpp"
#include "learn/agents/drqv2.hpp"

namespace hands::tools {

// One parameter tensor of the agent: where it lives and how PyTorch sees it.
struct TensorRef {
  enum class Layout { Plain, Conv, TrunkWeight };
  std::string name;              // PyTorch name, e.g. "critic.Q1.0.weight"
  int store = 0;                 // index into agent.stores()
  size_t offset = 0;             // into the store's buffers
  std::vector<int64_t> shape;    // PyTorch's shape
  Layout layout = Layout::Plain;
  int cin = 0, cout = 0;         // Conv: ours (3, 3, Cin, Cout)
  int oh = 0, ow = 0, maps = 0;  // TrunkWeight: the last conv's output (OH, OW, maps)
};
std::vector<TensorRef> agent_tensors(learn::Agent& agent);

// A tensor's values in PyTorch's layout, read from the store's parameters (or gradients), and the
// inverse.
std::vector<float> to_torch(learn::Agent& agent, const TensorRef& t, bool grad = false);
void from_torch(learn::Agent& agent, const TensorRef& t, const float* torch_values);
// The same on one store (t.store is not used).
std::vector<float> to_torch(learn::ParamStore& ps, const TensorRef& t, bool grad = false);
void from_torch(learn::ParamStore& ps, const TensorRef& t, const float* torch_values);

// The DrQ agent's tensors (stores as DrqAgent::stores()), for its golden test
// (tools/golden/drq_update.py): encoder_<cam>.convs.<2l>, encoder_<cam>.trunk.{0,1} (the critic's
// trunk), the same under encoder_<cam>_target, actor.trunk_<cam>.{0,1}, actor.policy.{0,2,4},
// critic.Q1/Q2.{0,2,4}, critic_target.Q1/Q2 and log_alpha (shape ()).
std::vector<TensorRef> drq_tensors(learn::DrqAgent& agent);

// The DAC agent's tensors (stores as DacAgent::stores()), for its golden test
// (tools/golden/dac_full_update.py): encoder_<cam>.convs.<2l>, encoder_<cam>.trunk.{0,1} (the
// shared encoder), the same under encoder_<cam>_target, actor.policy.{0,2,4} and
// actor_target.policy..., critic.Q1/Q2.{0,2,4}, critic_target.Q1/Q2, discriminator.{0,2,4}.
std::vector<TensorRef> dac_tensors(learn::DacAgent& agent);
// After agent.gather(...) (with its replay and demos still alive): every DAC tensor, manifest.json
// (format hands-dac-params-1: the DacConfig, each store's Adam step) and the batch into `dir`:
//   batch.frames_<kind>_<cam>.npy (B, 3 Fs, H, W) uint8, the unshifted stacks, kind obs, next or
//     expert; batch.shifts_<kind>_<cam>.npy (B, 2) int32 (dx, dy): the augmentation is
//     replicate-pad by batch.json's pad, then crop H x W at (dy, dx);
//   batch.obs_abs.npy, batch.next_abs.npy, batch.exp_abs.npy (B) absorbing flags (0 / 1);
//   batch.action.npy, batch.exp_action.npy (B, A); batch.discount.npy (B);
//   noise.target.npy (B, A) the standard normals of TD3's target policy smoothing;
//   noise.mix.npy (B) the gradient penalty's mixing weights u;
//   batch.json: update index (decides the delayed actor and target steps), pad, seed.
void export_dac(learn::DacAgent& agent, const std::string& dir, int64_t update_index);
// The DacConfig recorded in `dir`/manifest.json.
learn::DacConfig read_dac_config(const std::string& dir);
// The inverse of export_dac: the parameters (Adam state left alone) and the batch (the stacks cut
// with the recorded shifts by the agent's own augmentation kernel); returns the update index.
// Everything is read and checked before the agent changes; a missing file or a wrong shape
// throws hands::Error naming it.
int64_t import_dac(learn::DacAgent& agent, const std::string& dir);

// Writes every tensor and manifest.json into `dir` (created if missing).
void export_agent(learn::Agent& agent, const std::string& dir);
// Reads every tensor of `dir` into the agent's parameters (the Adam state is left alone); throws
// hands::Error naming the tensor on a missing file or a wrong shape.
void import_agent(learn::Agent& agent, const std::string& dir);
// The agent config recorded in `dir`/manifest.json.
learn::AgentConfig read_agent_config(const std::string& dir);

// After agent.gather(...): the batch's inputs and the exact Gaussian noise update_from_batch(step,
// update_index) will draw, into `dir`.
void export_batch(learn::Agent& agent, const std::string& dir, int64_t step, int64_t update_index);
// The inverse: fills the agent's batch from `dir` and returns its (step, update index). The noise
// files are not read back: the agent redraws the same values from its streams.
struct BatchIndex {
  int64_t step = 0, update_index = 0;
};
BatchIndex import_batch(learn::Agent& agent, const std::string& dir);

}  // namespace hands::tools
