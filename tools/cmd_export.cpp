// `hands export`: an agent's parameters and one sampled update batch as .npy files in PyTorch's
// layout (tools/interchange.hpp), for the PyTorch references (tools/golden/drqv2_update.py;
// learner=dac: tools/golden/dac_full_update.py).
// The agent is either a trainer run's (run=DIR: its config.txt rebuilds the agent as `hands train`
// does, checkpoint.bin's agent section fills it, the batch comes from the run's replay) or built
// from scratch from the preset and size keys, with its batch drawn from a replay of random frames,
// proprioception, actions and rewards (learner=dac: a replay of short terminal episodes and
// random demonstrations, so that absorbing rows appear in the batch).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "core/checkpoint.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "envs/task.hpp"
#include "tools/commands.hpp"
#include "tools/interchange.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace {

namespace fs = std::filesystem;

std::vector<std::string> preset_names() {
  std::vector<std::string> out = learn::agent_preset_names();
  for (const std::string& n : learn::dac_preset_names()) {
    if (std::find(out.begin(), out.end(), n) == out.end()) out.push_back(n);
  }
  return out;
}

Args export_args() {
  return Args("export", "Writes an agent's parameters and one sampled update batch as .npy files.",
              {ArgSpec::string("out", "", "output directory (required)"),
               ArgSpec::string("run", "", "a `hands train` run directory to export (the keys below "
                               "up to seed are then the run's)"),
               ArgSpec::choice("learner", "drqv2", {"drqv2", "dac"}, "the agent's learner"),
               ArgSpec::choice("agent", "h+3+p+vib3", preset_names(), "agent preset (learner=dac: h, 3 or h+3)"),
               ArgSpec::string("task", "button-press", "task whose regularisation weights the preset uses"),
               ArgSpec::real("beta", -1, -1, 1e9, "override every VIB weight (-1: the preset's)"),
               ArgSpec::real("l2_alpha", -1, -1, 1e12, "override the l2 weight (-1: the preset's)"),
               ArgSpec::integer("size", 84, 8, 512, "image height and width"),
               ArgSpec::integer("feature_dim", 50, 1, 4096, "trunk features per camera"),
               ArgSpec::integer("hidden", 1024, 1, 8192, "actor and critic hidden width"),
               ArgSpec::integer("disc_hidden", 128, 1, 8192, "learner=dac: discriminator hidden width"),
               ArgSpec::real("target_noise", 0.2, 0, 10, "learner=dac: TD3 target policy smoothing std"),
               ArgSpec::real("perturb", 0, 0, 10,
                             "learner=dac: add perturb x N(0, 1) to every target parameter and 4 perturb x "
                             "N(0, 1) to the LayerNorm gains and biases, so that targets differ from the "
                             "online networks and the LayerNorm parameters matter"),
               ArgSpec::integer("filters", 32, 1, 512, "encoder filters"),
               ArgSpec::integer("encoder_layers", 4, 1, 8, "encoder conv layers"),
               ArgSpec::integer("batch", 256, 1, 4096, "transitions in the batch"),
               ArgSpec::integer("proprio_dim", 4, 1, 64, "proprioception per frame"),
               ArgSpec::integer("action_dim", 4, 1, 16, "action dimension"),
               ArgSpec::integer("seed", 1, 0, int64_t{1} << 40, "agent and replay seed"),
               ArgSpec::integer("step", 200000, 0, int64_t{1} << 40, "agent step (sets the policy std)"),
               ArgSpec::integer("update_index", 0, 0, int64_t{1} << 40, "names the update's random streams"),
               ArgSpec::real("actor_gain", 1, 0, 1e6,
                             "scales the actor's output layer (> 1 saturates the tanh so that tests reach "
                             "the policy sample's clamp)")});
}

// A replay of two envs with uniformly random frames, proprioception, actions and rewards (with
// an episode boundary), enough for any batch to be drawn.
std::unique_ptr<learn::Replay> random_replay(const learn::AgentConfig& a, const std::string& path, uint64_t seed) {
  learn::ReplayConfig c;
  c.capacity = 200;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.spec.cameras.size());
  c.height = a.height;
  c.width = a.width;
  c.proprio_dim = a.proprio_dim;
  c.action_dim = a.action_dim;
  c.frame_stack = a.frame_stack;
  auto r = std::make_unique<learn::Replay>(c, path);
  Rng rng(seed, 0x45585054ull);
  learn::fill_random(*r, rng, 30, {17});
  return r;
}

// The trainer run in `dir`: an agent as `hands train` builds it (tools/train.cpp) with the
// checkpoint's parameters and Adam state, and the run's replay with the checkpoint's cursors.
// A layout that differs from the checkpoint's is refused by its length checks.
struct RunState {
  std::unique_ptr<learn::Agent> agent;
  std::unique_ptr<learn::Replay> replay;
};
RunState load_run(const std::string& dir) {
  Args t = train_args();
  std::vector<std::string> words;
  const std::string text = read_file((fs::path(dir) / "config.txt").string());
  for (size_t at = 0; at < text.size();) {
    const size_t end = std::min(text.find('\n', at), text.size());
    if (end > at) words.push_back(text.substr(at, end - at));
    at = end + 1;
  }
  t.parse(words);
  if (t.get_string("learner") != "drqv2") {
    throw ArgError("run", dir + " is a learner=" + t.get_string("learner") +
                              " run; export writes DrQ-v2 agents only");
  }
  const std::string task = t.get_string("task");
  const envs::TaskInfo info = envs::make_task(task)->info();
  learn::AgentConfig c;
  c.spec = learn::agent_preset(t.get_string("agent"), learn::task_regularisers(task));
  c.height = c.width = static_cast<int>(t.get_int("size"));
  c.proprio_dim = info.proprio_dim;
  c.action_dim = info.action_dim;
  c.feature_dim = static_cast<int>(t.get_int("feature_dim"));
  c.hidden = static_cast<int>(t.get_int("hidden"));
  c.encoder_layers = static_cast<int>(t.get_int("encoder_layers"));
  c.batch = static_cast<int>(t.get_int("batch"));
  c.lr = t.get_float("lr");
  c.std_steps = t.get_int("std_steps");
  c.max_act_batch = 1;
  c.seed = static_cast<uint64_t>(t.get_int("seed"));
  RunState r;
  r.agent = std::make_unique<learn::Agent>(c);

  const std::string path = (fs::path(dir) / "checkpoint.bin").string();
  const CheckpointFile ck = CheckpointFile::read(path);
  {
    ByteReader rd(ck.get("agent"), path + " [agent]");
    for (learn::ParamStore* ps : r.agent->stores()) {
      ps->set_step(rd.get<int64_t>());
      rd.get_array(ps->params(), ps->size());
      rd.get_array(ps->adam_m(), ps->size());
      rd.get_array(ps->adam_v(), ps->size());
    }
    if (!rd.done()) throw Error(path + ": agent section has extra data (another agent?)");
  }
  learn::ReplayConfig rc;
  rc.capacity = t.get_int("replay_capacity");
  if (rc.capacity == 0) {
    rc.capacity = (task == "handle-press-side" || task == "button-press" || task == "reach-hard") ? 100000 : 400000;
  }
  rc.num_envs = static_cast<int>(t.get_int("envs"));
  rc.cameras = static_cast<int>(c.spec.cameras.size());
  rc.height = rc.width = c.height;
  rc.proprio_dim = c.proprio_dim;
  rc.action_dim = c.action_dim;
  r.replay = std::make_unique<learn::Replay>(rc, (fs::path(dir) / "replay.bin").string(), true);
  ByteReader rd(ck.get("replay"), path + " [replay]");
  learn::Replay::State st;
  st.written = rd.get_vector<int64_t>();
  st.episode_start = rd.get_vector<int64_t>();
  r.replay->restore(st);
  return r;
}

// learner=dac: a DAC agent from the preset and size keys, a replay whose episodes (both envs) are
// 4 observations long and end with a terminal one (a third of the transitions lead to the
// absorbing state: half the sampled rows are ordinary, a quarter terminal, a quarter absorbing),
// random demonstrations (every other episode terminal), one gathered batch.
int run_dac(const Args& a, const std::string& out) {
  if (!a.get_string("run").empty()) throw ArgError("run", "learner=dac exports build their agent from scratch");
  learn::DacConfig c = learn::dac_preset(a.get_string("agent"));
  c.height = c.width = static_cast<int>(a.get_int("size"));
  c.feature_dim = static_cast<int>(a.get_int("feature_dim"));
  c.actor_hidden = c.critic_hidden = static_cast<int>(a.get_int("hidden"));
  c.disc_hidden = static_cast<int>(a.get_int("disc_hidden"));
  c.filters = static_cast<int>(a.get_int("filters"));
  c.encoder_layers = static_cast<int>(a.get_int("encoder_layers"));
  c.batch = static_cast<int>(a.get_int("batch"));
  c.action_dim = static_cast<int>(a.get_int("action_dim"));
  c.target_noise = static_cast<float>(a.get_float("target_noise"));
  c.max_act_batch = 1;
  c.seed = static_cast<uint64_t>(a.get_int("seed"));
  Rng demo_rng(c.seed, 0x44454d4full);
  const learn::Demos demos = learn::random_demos(demo_rng, c.cameras, 6, 4, c.height, c.width, c.action_dim);
  learn::DacAgent agent(c, demos);
  auto stores = agent.stores();
  const int C = agent.num_cameras();
  {
    const learn::Linear& out_layer = agent.actor().layer(2);
    float* w = stores[static_cast<size_t>(C)]->param(out_layer.w);
    for (int i = 0; i < out_layer.in * out_layer.out; ++i) w[i] *= static_cast<float>(a.get_float("actor_gain"));
    stores.back()->copy_params_from(*stores[static_cast<size_t>(C)]);  // the target actor
  }
  const float perturb = static_cast<float>(a.get_float("perturb"));
  if (perturb > 0) {
    Rng rng(c.seed, 0x50455254ull);
    for (int cam = 0; cam < C; ++cam) {
      learn::ParamStore& ps = *stores[static_cast<size_t>(cam)];
      const learn::Trunk& t = agent.trunk(cam);
      for (int j = 0; j < t.width(); ++j) {
        ps.param(t.gamma())[j] += 4 * perturb * rng.normal();
        ps.param(t.beta())[j] += 4 * perturb * rng.normal();
      }
      stores[static_cast<size_t>(C + 3 + cam)]->copy_params_from(ps);  // its target
    }
    for (size_t s = static_cast<size_t>(C) + 3; s < stores.size(); ++s) {
      for (size_t i = 0; i < stores[s]->size(); ++i) stores[s]->params()[i] += perturb * rng.normal();
    }
  }

  fs::create_directories(out);
  const std::string replay_path = (fs::path(out) / "replay.tmp").string();
  {
    learn::ReplayConfig rc;
    rc.capacity = 200;
    rc.num_envs = 2;
    rc.cameras = C;
    rc.height = c.height;
    rc.width = c.width;
    rc.proprio_dim = 4;
    rc.action_dim = c.action_dim;
    rc.nstep = 1;
    learn::Replay replay(rc, replay_path);
    Rng rng(c.seed, 0x45585054ull);
    std::vector<uint8_t> frames(size_t(2) * static_cast<size_t>(C) * 3 * static_cast<size_t>(c.height * c.width));
    std::vector<float> proprio(2 * 4), actions(2 * static_cast<size_t>(c.action_dim)), rewards(2);
    for (int t = 0; t < 30; ++t) {
      for (auto& v : frames) v = static_cast<uint8_t>(rng.next_u32() & 0xff);
      for (auto& v : proprio) v = rng.uniform() - 0.5f;
      for (auto& v : actions) v = 2.f * rng.uniform() - 1.f;
      for (auto& v : rewards) v = rng.uniform();
      const uint8_t first[2] = {uint8_t(t % 4 == 0), uint8_t(t % 4 == 0)};
      const uint8_t terminal[2] = {uint8_t(t % 4 == 3), uint8_t(t % 4 == 3)};
      replay.add(frames.data(), proprio.data(), actions.data(), rewards.data(), first, terminal);
    }
    Rng rng_b(c.seed, 0x42415443ull);
    agent.gather(replay, rng_b, a.get_int("update_index"));
    export_dac(agent, out, a.get_int("update_index"));
  }
  fs::remove(replay_path);
  std::printf("wrote %s: %zu DAC tensors and one batch of %d\n", out.c_str(), dac_tensors(agent).size(), c.batch);
  return 0;
}

int run(const Args& a) {
  const std::string out = a.get_string("out");
  if (out.empty()) throw ArgError("out", "required: the directory to write");
  if (a.get_string("learner") == "dac") return run_dac(a, out);
  if (!a.get_string("run").empty()) {
    RunState r = load_run(a.get_string("run"));
    if (r.replay->size() < 1) throw Error(a.get_string("run") + ": the replay holds no transition yet");
    Rng rng(r.agent->config().seed, 0x42415443ull);
    r.agent->gather(*r.replay, rng, a.get_int("update_index"));
    export_agent(*r.agent, out);
    export_batch(*r.agent, out, a.get_int("step"), a.get_int("update_index"));
    std::printf("wrote %s: %s's %zu tensors and one batch of %d from its replay\n", out.c_str(),
                a.get_string("run").c_str(), agent_tensors(*r.agent).size(), r.agent->config().batch);
    return 0;
  }
  learn::AgentConfig c;
  c.spec = learn::agent_preset(a.get_string("agent"), learn::task_regularisers(a.get_string("task")));
  if (a.get_float("beta") >= 0) {
    for (float& b : c.spec.vib_beta) b = b >= 0 ? static_cast<float>(a.get_float("beta")) : b;
  }
  if (a.get_float("l2_alpha") >= 0 && c.spec.l2_from >= 0) c.spec.l2_alpha = static_cast<float>(a.get_float("l2_alpha"));
  c.height = c.width = static_cast<int>(a.get_int("size"));
  c.feature_dim = static_cast<int>(a.get_int("feature_dim"));
  c.hidden = static_cast<int>(a.get_int("hidden"));
  c.filters = static_cast<int>(a.get_int("filters"));
  c.encoder_layers = static_cast<int>(a.get_int("encoder_layers"));
  c.batch = static_cast<int>(a.get_int("batch"));
  c.proprio_dim = static_cast<int>(a.get_int("proprio_dim"));
  c.action_dim = static_cast<int>(a.get_int("action_dim"));
  c.max_act_batch = 1;
  c.seed = static_cast<uint64_t>(a.get_int("seed"));
  learn::Agent agent(c);
  {
    const learn::Linear& out_layer = agent.actor().layer(2);
    float* w = agent.stores()[static_cast<size_t>(agent.num_cameras())]->param(out_layer.w);
    for (int i = 0; i < out_layer.in * out_layer.out; ++i) w[i] *= static_cast<float>(a.get_float("actor_gain"));
  }

  fs::create_directories(out);
  const std::string replay_path = (fs::path(out) / "replay.tmp").string();
  {
    auto replay = random_replay(c, replay_path, c.seed);
    Rng rng(c.seed, 0x42415443ull);
    agent.gather(*replay, rng, a.get_int("update_index"));
  }
  fs::remove(replay_path);
  export_agent(agent, out);
  export_batch(agent, out, a.get_int("step"), a.get_int("update_index"));
  std::printf("wrote %s: %zu tensors and one batch of %d\n", out.c_str(), agent_tensors(agent).size(), c.batch);
  return 0;
}

}  // namespace

Command command_export() {
  return {"export", "write an agent's parameters and one update batch as .npy files (PyTorch layout)",
          export_args, run};
}

}  // namespace hands::tools
