#include "tools/interchange.hpp"

#include <nlohmann/json.hpp>

#include <cstring>
#include <filesystem>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/npy.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::tools {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kFormat = "hands-drqv2-params-1";
constexpr const char* kDacFormat = "hands-dac-params-1";

std::string path_in(const std::string& dir, const std::string& file) { return (fs::path(dir) / file).string(); }

// "encoder_h" -> "h": the camera's short name in batch file names.
std::string camera_tag(const std::string& store_name) { return store_name.substr(std::strlen("encoder_")); }

TensorRef tensor(std::string name, int store, size_t offset, std::vector<int64_t> shape,
                 TensorRef::Layout layout = TensorRef::Layout::Plain) {
  TensorRef t;
  t.name = std::move(name);
  t.store = store;
  t.offset = offset;
  t.shape = std::move(shape);
  t.layout = layout;
  return t;
}

void add_linear(std::vector<TensorRef>& out, const std::string& prefix, int store, const learn::Linear& l) {
  out.push_back(tensor(prefix + ".weight", store, l.w, {l.out, l.in}));
  out.push_back(tensor(prefix + ".bias", store, l.b, {l.out}));
}

void add_mlp(std::vector<TensorRef>& out, const std::string& prefix, int store, const learn::Mlp& m) {
  for (int i = 0; i < 3; ++i) add_linear(out, prefix + "." + std::to_string(2 * i), store, m.layer(i));
}

// One camera's encoder (convs, then the trunk's Linear and LayerNorm) under `prefix`, PyTorch's
// module names and layouts.
void add_encoder(std::vector<TensorRef>& out, const std::string& prefix, int store, const learn::Encoder& enc,
                 const learn::Trunk& t) {
  const auto& convs = enc.convs();
  for (size_t l = 0; l < convs.size(); ++l) {
    const auto& d = convs[l].dims;
    const std::string p = prefix + ".convs." + std::to_string(2 * l);
    TensorRef w = tensor(p + ".weight", store, convs[l].w, {d.cout, d.cin, 3, 3}, TensorRef::Layout::Conv);
    w.cin = d.cin;
    w.cout = d.cout;
    out.push_back(w);
    out.push_back(tensor(p + ".bias", store, convs[l].b, {d.cout}));
  }
  const auto& last = convs.back().dims;
  TensorRef w = tensor(prefix + ".trunk.0.weight", store, t.fc().w, {t.width(), t.in_dim()},
                       TensorRef::Layout::TrunkWeight);
  w.oh = last.oh;
  w.ow = last.ow;
  w.maps = last.cout;
  out.push_back(w);
  out.push_back(tensor(prefix + ".trunk.0.bias", store, t.fc().b, {t.width()}));
  out.push_back(tensor(prefix + ".trunk.1.weight", store, t.gamma(), {t.width()}));
  out.push_back(tensor(prefix + ".trunk.1.bias", store, t.beta(), {t.width()}));
}

json config_json(const learn::AgentConfig& c) {
  const learn::AgentSpec& s = c.spec;
  return {{"preset", s.name},        {"cameras", s.cameras},
          {"proprio", s.proprio},    {"vib_beta", s.vib_beta},
          {"l2_from", s.l2_from},    {"l2_to", s.l2_to},
          {"l2_alpha", s.l2_alpha},  {"height", c.height},
          {"width", c.width},        {"frame_stack", c.frame_stack},
          {"proprio_dim", c.proprio_dim}, {"action_dim", c.action_dim},
          {"feature_dim", c.feature_dim}, {"hidden", c.hidden},
          {"encoder_layers", c.encoder_layers}, {"filters", c.filters},
          {"batch", c.batch},        {"lr", c.lr},
          {"tau", c.tau},            {"std_clip", c.std_clip},
          {"std_init", c.std_init},  {"std_final", c.std_final},
          {"std_steps", c.std_steps}, {"max_act_batch", c.max_act_batch},
          {"seed", c.seed}};
}

json read_json(const std::string& path) {
  try {
    return json::parse(read_file(path));
  } catch (const json::exception& e) {
    throw Error(path + ": " + e.what());
  }
}

// The array `name` of `dir`, which must exist with exactly `shape`.
NpyArray read_checked(const std::string& dir, const std::string& name, const std::vector<int64_t>& shape) {
  const std::string path = path_in(dir, name + ".npy");
  if (!fs::exists(path)) throw Error(name + ": missing " + path);
  NpyArray a = read_npy(path);
  if (a.shape != shape) {
    throw Error(name + ": shape " + shape_string(a.shape) + " in " + path + " where the agent has " + shape_string(shape));
  }
  return a;
}

std::vector<float> read_f32(const std::string& dir, const std::string& name, const std::vector<int64_t>& shape) {
  return read_checked(dir, name, shape).f32(name + " (" + path_in(dir, name + ".npy") + ")");
}

std::vector<uint8_t> read_u8(const std::string& dir, const std::string& name, const std::vector<int64_t>& shape) {
  return read_checked(dir, name, shape).u8(name + " (" + path_in(dir, name + ".npy") + ")");
}

}  // namespace

std::vector<TensorRef> agent_tensors(learn::Agent& agent) {
  std::vector<TensorRef> out;
  const auto names = agent.store_names();
  const int C = agent.num_cameras();
  for (int c = 0; c < C; ++c) {
    add_encoder(out, names[c], c, agent.encoder(c), agent.trunk(c));
  }
  add_mlp(out, "actor.policy", C, agent.actor());
  add_mlp(out, "critic.Q1", C + 1, agent.q(0, false));
  add_mlp(out, "critic.Q2", C + 1, agent.q(1, false));
  add_mlp(out, "critic_target.Q1", C + 2, agent.q(0, true));
  add_mlp(out, "critic_target.Q2", C + 2, agent.q(1, true));
  return out;
}

std::vector<TensorRef> drq_tensors(learn::DrqAgent& agent) {
  std::vector<TensorRef> out;
  const auto names = agent.store_names();
  const int C = agent.num_cameras();
  auto add_trunk = [&](const std::string& prefix, int store, const learn::Trunk& t, const learn::Encoder& enc) {
    const auto& last = enc.convs().back().dims;
    TensorRef w = tensor(prefix + ".0.weight", store, t.fc().w, {t.width(), t.in_dim()}, TensorRef::Layout::TrunkWeight);
    w.oh = last.oh;
    w.ow = last.ow;
    w.maps = last.cout;
    out.push_back(w);
    out.push_back(tensor(prefix + ".0.bias", store, t.fc().b, {t.width()}));
    out.push_back(tensor(prefix + ".1.weight", store, t.gamma(), {t.width()}));
    out.push_back(tensor(prefix + ".1.bias", store, t.beta(), {t.width()}));
  };
  // The target stores have the online ones' layout: the same offsets.
  for (int target = 0; target < 2; ++target) {
    for (int c = 0; c < C; ++c) {
      const int store = target ? C + 2 + c : c;
      const learn::Encoder& enc = agent.encoder(c);
      const auto& convs = enc.convs();
      for (size_t l = 0; l < convs.size(); ++l) {
        const auto& d = convs[l].dims;
        const std::string p = names[store] + ".convs." + std::to_string(2 * l);
        TensorRef w = tensor(p + ".weight", store, convs[l].w, {d.cout, d.cin, 3, 3}, TensorRef::Layout::Conv);
        w.cin = d.cin;
        w.cout = d.cout;
        out.push_back(w);
        out.push_back(tensor(p + ".bias", store, convs[l].b, {d.cout}));
      }
      add_trunk(names[store] + ".trunk", store, agent.critic_trunk(c), enc);
    }
  }
  for (int c = 0; c < C; ++c) {
    add_trunk("actor.trunk_" + agent.config().cameras[static_cast<size_t>(c)], C, agent.actor_trunk(c), agent.encoder(c));
  }
  add_mlp(out, "actor.policy", C, agent.actor());
  add_mlp(out, "critic.Q1", C + 1, agent.q(0));
  add_mlp(out, "critic.Q2", C + 1, agent.q(1));
  add_mlp(out, "critic_target.Q1", 2 * C + 2, agent.q(0));
  add_mlp(out, "critic_target.Q2", 2 * C + 2, agent.q(1));
  out.push_back(tensor("log_alpha", 2 * C + 3, 0, {}));
  return out;
}

std::vector<TensorRef> dac_tensors(learn::DacAgent& agent) {
  std::vector<TensorRef> out;
  const auto names = agent.store_names();
  const int C = agent.num_cameras();
  // The target stores have the online ones' layout: the same offsets.
  for (int target = 0; target < 2; ++target) {
    for (int c = 0; c < C; ++c) {
      const int store = target ? C + 3 + c : c;
      add_encoder(out, names[store], store, agent.encoder(c), agent.trunk(c));
    }
  }
  add_mlp(out, "actor.policy", C, agent.actor());
  add_mlp(out, "critic.Q1", C + 1, agent.q(0));
  add_mlp(out, "critic.Q2", C + 1, agent.q(1));
  add_mlp(out, "discriminator", C + 2, agent.disc());
  add_mlp(out, "critic_target.Q1", 2 * C + 3, agent.q(0));
  add_mlp(out, "critic_target.Q2", 2 * C + 3, agent.q(1));
  add_mlp(out, "actor_target.policy", 2 * C + 4, agent.actor());
  return out;
}

std::vector<float> to_torch(learn::Agent& agent, const TensorRef& t, bool grad) {
  return to_torch(*agent.stores().at(t.store), t, grad);
}

void from_torch(learn::Agent& agent, const TensorRef& t, const float* v) {
  from_torch(*agent.stores().at(t.store), t, v);
}

std::vector<float> to_torch(learn::ParamStore& ps, const TensorRef& t, bool grad) {
  const float* src = grad ? ps.grad(t.offset) : ps.param(t.offset);
  int64_t n = 1;
  for (int64_t d : t.shape) n *= d;
  std::vector<float> out(static_cast<size_t>(n));
  switch (t.layout) {
    case TensorRef::Layout::Plain:
      std::memcpy(out.data(), src, sizeof(float) * out.size());
      break;
    case TensorRef::Layout::Conv:
      // torch [co][ci][ky][kx] = ours [ky][kx][ci][co]
      for (int co = 0; co < t.cout; ++co)
        for (int ci = 0; ci < t.cin; ++ci)
          for (int k = 0; k < 9; ++k)
            out[(static_cast<size_t>(co) * t.cin + ci) * 9 + k] = src[(static_cast<size_t>(k) * t.cin + ci) * t.cout + co];
      break;
    case TensorRef::Layout::TrunkWeight: {
      // torch column (f, y, x) = ours (y, x, f), row by row.
      const size_t in = static_cast<size_t>(t.shape[1]), hw = static_cast<size_t>(t.oh) * t.ow;
      for (int64_t o = 0; o < t.shape[0]; ++o)
        for (size_t p = 0; p < hw; ++p)
          for (int f = 0; f < t.maps; ++f)
            out[static_cast<size_t>(o) * in + f * hw + p] = src[static_cast<size_t>(o) * in + p * t.maps + f];
      break;
    }
  }
  return out;
}

void from_torch(learn::ParamStore& ps, const TensorRef& t, const float* v) {
  float* dst = ps.param(t.offset);
  int64_t n = 1;
  for (int64_t d : t.shape) n *= d;
  switch (t.layout) {
    case TensorRef::Layout::Plain:
      std::memcpy(dst, v, sizeof(float) * static_cast<size_t>(n));
      break;
    case TensorRef::Layout::Conv:
      for (int co = 0; co < t.cout; ++co)
        for (int ci = 0; ci < t.cin; ++ci)
          for (int k = 0; k < 9; ++k)
            dst[(static_cast<size_t>(k) * t.cin + ci) * t.cout + co] = v[(static_cast<size_t>(co) * t.cin + ci) * 9 + k];
      break;
    case TensorRef::Layout::TrunkWeight: {
      const size_t in = static_cast<size_t>(t.shape[1]), hw = static_cast<size_t>(t.oh) * t.ow;
      for (int64_t o = 0; o < t.shape[0]; ++o)
        for (size_t p = 0; p < hw; ++p)
          for (int f = 0; f < t.maps; ++f)
            dst[static_cast<size_t>(o) * in + p * t.maps + f] = v[static_cast<size_t>(o) * in + f * hw + p];
      break;
    }
  }
}

void export_agent(learn::Agent& agent, const std::string& dir) {
  fs::create_directories(dir);
  json tensors = json::array();
  for (const TensorRef& t : agent_tensors(agent)) {
    const std::string file = t.name + ".npy";
    write_npy(path_in(dir, file), to_torch(agent, t).data(), t.shape);
    tensors.push_back({{"name", t.name}, {"file", file}, {"shape", t.shape}, {"dtype", "float32"}});
  }
  json stores = json::array();
  const auto names = agent.store_names();
  const auto ps = agent.stores();
  for (size_t s = 0; s < ps.size(); ++s) stores.push_back({{"name", names[s]}, {"adam_steps", ps[s]->step()}});
  const json m = {{"format", kFormat}, {"config", config_json(agent.config())}, {"stores", stores}, {"tensors", tensors}};
  write_file_atomic(path_in(dir, "manifest.json"), m.dump(1) + "\n");
}

void import_agent(learn::Agent& agent, const std::string& dir) {
  // Everything is read and checked before the first parameter changes.
  const std::vector<TensorRef> tensors = agent_tensors(agent);
  std::vector<std::vector<float>> values;
  for (const TensorRef& t : tensors) values.push_back(read_f32(dir, t.name, t.shape));
  for (size_t i = 0; i < tensors.size(); ++i) from_torch(agent, tensors[i], values[i].data());
}

learn::AgentConfig read_agent_config(const std::string& dir) {
  const std::string path = path_in(dir, "manifest.json");
  const json m = read_json(path);
  try {
    if (m.at("format") != kFormat) throw Error(path + ": format " + m.at("format").dump() + ", expected " + kFormat);
    const json& j = m.at("config");
    learn::AgentConfig c;
    learn::AgentSpec& s = c.spec;
    j.at("preset").get_to(s.name);
    j.at("cameras").get_to(s.cameras);
    j.at("proprio").get_to(s.proprio);
    j.at("vib_beta").get_to(s.vib_beta);
    j.at("l2_from").get_to(s.l2_from);
    j.at("l2_to").get_to(s.l2_to);
    j.at("l2_alpha").get_to(s.l2_alpha);
    j.at("height").get_to(c.height);
    j.at("width").get_to(c.width);
    j.at("frame_stack").get_to(c.frame_stack);
    j.at("proprio_dim").get_to(c.proprio_dim);
    j.at("action_dim").get_to(c.action_dim);
    j.at("feature_dim").get_to(c.feature_dim);
    j.at("hidden").get_to(c.hidden);
    j.at("encoder_layers").get_to(c.encoder_layers);
    j.at("filters").get_to(c.filters);
    j.at("batch").get_to(c.batch);
    j.at("lr").get_to(c.lr);
    j.at("tau").get_to(c.tau);
    j.at("std_clip").get_to(c.std_clip);
    j.at("std_init").get_to(c.std_init);
    j.at("std_final").get_to(c.std_final);
    j.at("std_steps").get_to(c.std_steps);
    j.at("max_act_batch").get_to(c.max_act_batch);
    j.at("seed").get_to(c.seed);
    return c;
  } catch (const json::exception& e) {
    throw Error(path + ": " + e.what());
  }
}

void export_batch(learn::Agent& agent, const std::string& dir, int64_t step, int64_t update_index) {
  fs::create_directories(dir);
  const learn::AgentConfig& c = agent.config();
  const int64_t B = c.batch, H = c.height, W = c.width, ch = 3 * c.frame_stack, F = c.feature_dim;
  const int64_t A = c.action_dim, pc = static_cast<int64_t>(c.frame_stack) * c.proprio_dim;
  const learn::Agent::BatchInputs in = agent.batch_inputs();
  const auto names = agent.store_names();
  json files = json::array();
  auto put = [&](const std::string& name, const auto* data, const std::vector<int64_t>& shape) {
    write_npy(path_in(dir, name + ".npy"), data, shape);
    files.push_back(name + ".npy");
  };
  std::vector<uint8_t> chw(static_cast<size_t>(B * ch * H * W));
  std::vector<float> eps(static_cast<size_t>(B * std::max(F, A)));
  for (int cam = 0; cam < agent.num_cameras(); ++cam) {
    const std::string tag = camera_tag(names[cam]);
    for (int which = 0; which < 2; ++which) {
      // (B, H, W, C) -> (B, C, H, W)
      const uint8_t* hwc = which == 0 ? in.obs[cam] : in.next[cam];
      for (int64_t b = 0; b < B; ++b)
        for (int64_t y = 0; y < H; ++y)
          for (int64_t x = 0; x < W; ++x)
            for (int64_t k = 0; k < ch; ++k)
              chw[static_cast<size_t>(((b * ch + k) * H + y) * W + x)] = hwc[((b * H + y) * W + x) * ch + k];
      put(std::string(which == 0 ? "batch.obs_" : "batch.next_obs_") + tag, chw.data(), {B, ch, H, W});
      if (c.spec.vib_beta[cam] >= 0) {
        const auto purpose = which == 0 ? learn::Agent::kVibObs : learn::Agent::kVibNext;
        kernels::normal_fill(eps.data(), static_cast<size_t>(B * F), c.seed, learn::Agent::stream(purpose, cam, update_index), 0);
        put(std::string(which == 0 ? "noise.vib_obs_" : "noise.vib_next_") + tag, eps.data(), {B, F});
      }
    }
  }
  put("batch.p_obs", in.p_obs, {B, pc});
  put("batch.p_next", in.p_next, {B, pc});
  put("batch.action", in.action, {B, A});
  put("batch.reward", in.reward, {B});
  put("batch.discount", in.discount, {B});
  kernels::normal_fill(eps.data(), static_cast<size_t>(B * A), c.seed, learn::Agent::stream(learn::Agent::kTargetNoise, 0, update_index), 0);
  put("noise.target", eps.data(), {B, A});
  kernels::normal_fill(eps.data(), static_cast<size_t>(B * A), c.seed, learn::Agent::stream(learn::Agent::kActorNoise, 0, update_index), 0);
  put("noise.actor", eps.data(), {B, A});
  const json m = {{"step", step},           {"update_index", update_index},
                  {"stddev", agent.stddev(step)}, {"std_clip", c.std_clip},
                  {"seed", c.seed},         {"files", files}};
  write_file_atomic(path_in(dir, "batch.json"), m.dump(1) + "\n");
}

BatchIndex import_batch(learn::Agent& agent, const std::string& dir) {
  const std::string path = path_in(dir, "batch.json");
  const json m = read_json(path);
  BatchIndex out;
  try {
    m.at("step").get_to(out.step);
    m.at("update_index").get_to(out.update_index);
  } catch (const json::exception& e) {
    throw Error(path + ": " + e.what());
  }
  const learn::AgentConfig& c = agent.config();
  const int64_t B = c.batch, H = c.height, W = c.width, ch = 3 * c.frame_stack;
  const int64_t A = c.action_dim, pc = static_cast<int64_t>(c.frame_stack) * c.proprio_dim;
  learn::Agent::BatchInputs in = agent.batch_inputs();
  const auto names = agent.store_names();
  for (int cam = 0; cam < agent.num_cameras(); ++cam) {
    const std::string tag = camera_tag(names[cam]);
    for (int which = 0; which < 2; ++which) {
      const auto chw = read_u8(dir, std::string(which == 0 ? "batch.obs_" : "batch.next_obs_") + tag, {B, ch, H, W});
      uint8_t* hwc = which == 0 ? in.obs[cam] : in.next[cam];
      for (int64_t b = 0; b < B; ++b)
        for (int64_t y = 0; y < H; ++y)
          for (int64_t x = 0; x < W; ++x)
            for (int64_t k = 0; k < ch; ++k)
              hwc[((b * H + y) * W + x) * ch + k] = chw[static_cast<size_t>(((b * ch + k) * H + y) * W + x)];
    }
  }
  auto get = [&](const std::string& name, float* dst, const std::vector<int64_t>& shape) {
    const auto v = read_f32(dir, name, shape);
    std::memcpy(dst, v.data(), sizeof(float) * v.size());
  };
  get("batch.p_obs", in.p_obs, {B, pc});
  get("batch.p_next", in.p_next, {B, pc});
  get("batch.action", in.action, {B, A});
  get("batch.reward", in.reward, {B});
  // Per sample since the replay has terminals; an export made before holds one scalar for all.
  if (read_npy(path_in(dir, "batch.discount.npy")).shape.empty()) {
    std::fill(in.discount, in.discount + B, read_f32(dir, "batch.discount", {})[0]);
  } else {
    get("batch.discount", in.discount, {B});
  }
  return out;
}

// ---- DAC ----------------------------------------------------------------------------------------

namespace {

const char* const kDacKinds[3] = {"obs", "next", "expert"};

json dac_config_json(const learn::DacConfig& c) {
  return {{"preset", c.name},
          {"cameras", c.cameras},
          {"height", c.height},
          {"width", c.width},
          {"frame_stack", c.frame_stack},
          {"action_dim", c.action_dim},
          {"feature_dim", c.feature_dim},
          {"actor_hidden", c.actor_hidden},
          {"critic_hidden", c.critic_hidden},
          {"disc_hidden", c.disc_hidden},
          {"encoder_layers", c.encoder_layers},
          {"filters", c.filters},
          {"batch", c.batch},
          {"lr", c.lr},
          {"tau", c.tau},
          {"gamma", c.gamma},
          {"expl_std", c.expl_std},
          {"target_noise", c.target_noise},
          {"target_clip", c.target_clip},
          {"actor_every", c.actor_every},
          {"target_every", c.target_every},
          {"gp_weight", c.gp_weight},
          {"absorbing", c.absorbing},
          {"augment", c.augment},
          {"max_act_batch", c.max_act_batch},
          {"seed", c.seed}};
}

// "encoder_h" -> "h" for DAC's store names too.
std::vector<std::string> dac_camera_tags(const learn::DacAgent& agent) {
  std::vector<std::string> out;
  const auto names = agent.store_names();
  for (int c = 0; c < agent.num_cameras(); ++c) out.push_back(camera_tag(names[static_cast<size_t>(c)]));
  return out;
}

}  // namespace

void export_dac(learn::DacAgent& agent, const std::string& dir, int64_t update_index) {
  fs::create_directories(dir);
  const learn::DacConfig& c = agent.config();
  const std::vector<TensorRef> refs = dac_tensors(agent);
  const auto stores = agent.stores();
  json tensors = json::array();
  for (const TensorRef& t : refs) {
    const std::string file = t.name + ".npy";
    write_npy(path_in(dir, file), to_torch(*stores[static_cast<size_t>(t.store)], t).data(), t.shape);
    tensors.push_back({{"name", t.name}, {"file", file}, {"shape", t.shape}, {"dtype", "float32"}});
  }
  json store_list = json::array();
  const auto names = agent.store_names();
  for (size_t s = 0; s < stores.size(); ++s) store_list.push_back({{"name", names[s]}, {"adam_steps", stores[s]->step()}});
  const json m = {{"format", kDacFormat}, {"config", dac_config_json(c)}, {"stores", store_list}, {"tensors", tensors}};
  write_file_atomic(path_in(dir, "manifest.json"), m.dump(1) + "\n");

  const int64_t B = c.batch, H = c.height, W = c.width, Fs = c.frame_stack, A = c.action_dim;
  const size_t frame = static_cast<size_t>(3 * H * W);
  const learn::DacAgent::BatchInputs in = agent.batch_inputs();
  const auto tags = dac_camera_tags(agent);
  json files = json::array();
  auto put = [&](const std::string& name, const auto* data, const std::vector<int64_t>& shape) {
    write_npy(path_in(dir, name + ".npy"), data, shape);
    files.push_back(name + ".npy");
  };
  std::vector<uint8_t> chw(static_cast<size_t>(B * Fs) * frame);
  std::vector<int32_t> shifts(static_cast<size_t>(2 * B));
  for (size_t cam = 0; cam < tags.size(); ++cam) {
    for (int k = 0; k < 3; ++k) {
      // Stack (3 Fs, H, W) of sample b = its Fs frames (3, H, W) one after the other.
      for (int64_t i = 0; i < B * Fs; ++i) std::memcpy(chw.data() + static_cast<size_t>(i) * frame, in.frames[cam][k][i], frame);
      for (int64_t i = 0; i < 2 * B; ++i) shifts[static_cast<size_t>(i)] = in.shifts[cam][k][i];
      const std::string suffix = std::string(kDacKinds[k]) + "_" + tags[cam];
      put("batch.frames_" + suffix, chw.data(), {B, 3 * Fs, H, W});
      put("batch.shifts_" + suffix, shifts.data(), {B, 2});
    }
  }
  put("batch.obs_abs", in.obs_abs, {B});
  put("batch.next_abs", in.next_abs, {B});
  put("batch.exp_abs", in.exp_abs, {B});
  put("batch.action", in.action, {B, A});
  put("batch.exp_action", in.exp_action, {B, A});
  put("batch.discount", in.discount, {B});
  put("noise.target", in.eps_target, {B, A});
  put("noise.mix", in.mix, {B});
  const json b = {{"update_index", update_index}, {"pad", learn::DacAgent::kPad}, {"seed", c.seed}, {"files", files}};
  write_file_atomic(path_in(dir, "batch.json"), b.dump(1) + "\n");
}

learn::DacConfig read_dac_config(const std::string& dir) {
  const std::string path = path_in(dir, "manifest.json");
  const json m = read_json(path);
  try {
    if (m.at("format") != kDacFormat) throw Error(path + ": format " + m.at("format").dump() + ", expected " + kDacFormat);
    const json& j = m.at("config");
    learn::DacConfig c = learn::dac_preset(j.at("preset").get<std::string>());
    j.at("cameras").get_to(c.cameras);
    j.at("height").get_to(c.height);
    j.at("width").get_to(c.width);
    j.at("frame_stack").get_to(c.frame_stack);
    j.at("action_dim").get_to(c.action_dim);
    j.at("feature_dim").get_to(c.feature_dim);
    j.at("actor_hidden").get_to(c.actor_hidden);
    j.at("critic_hidden").get_to(c.critic_hidden);
    j.at("disc_hidden").get_to(c.disc_hidden);
    j.at("encoder_layers").get_to(c.encoder_layers);
    j.at("filters").get_to(c.filters);
    j.at("batch").get_to(c.batch);
    j.at("lr").get_to(c.lr);
    j.at("tau").get_to(c.tau);
    j.at("gamma").get_to(c.gamma);
    j.at("expl_std").get_to(c.expl_std);
    j.at("target_noise").get_to(c.target_noise);
    j.at("target_clip").get_to(c.target_clip);
    j.at("actor_every").get_to(c.actor_every);
    j.at("target_every").get_to(c.target_every);
    j.at("gp_weight").get_to(c.gp_weight);
    j.at("absorbing").get_to(c.absorbing);
    j.at("augment").get_to(c.augment);
    j.at("max_act_batch").get_to(c.max_act_batch);
    j.at("seed").get_to(c.seed);
    return c;
  } catch (const json::exception& e) {
    throw Error(path + ": " + e.what());
  }
}

int64_t import_dac(learn::DacAgent& agent, const std::string& dir) {
  const std::string path = path_in(dir, "batch.json");
  const json m = read_json(path);
  int64_t update_index = 0;
  int pad = 0;
  try {
    m.at("update_index").get_to(update_index);
    m.at("pad").get_to(pad);
  } catch (const json::exception& e) {
    throw Error(path + ": " + e.what());
  }
  if (pad != learn::DacAgent::kPad) {
    throw Error(path + ": pad " + std::to_string(pad) + " where the agent shifts by " + std::to_string(learn::DacAgent::kPad));
  }
  const learn::DacConfig& c = agent.config();
  const int64_t B = c.batch, H = c.height, W = c.width, Fs = c.frame_stack, A = c.action_dim;
  // Everything is read and checked before the agent changes.
  const std::vector<TensorRef> refs = dac_tensors(agent);
  std::vector<std::vector<float>> values;
  for (const TensorRef& t : refs) values.push_back(read_f32(dir, t.name, t.shape));
  const auto tags = dac_camera_tags(agent);
  std::vector<std::vector<uint8_t>> stacks;
  std::vector<std::vector<int32_t>> shifts;
  for (const std::string& tag : tags) {
    for (int k = 0; k < 3; ++k) {
      const std::string suffix = std::string(kDacKinds[k]) + "_" + tag;
      stacks.push_back(read_u8(dir, "batch.frames_" + suffix, {B, 3 * Fs, H, W}));
      const std::string sname = "batch.shifts_" + suffix;
      shifts.push_back(read_checked(dir, sname, {B, 2}).i32(sname + " (" + path_in(dir, sname + ".npy") + ")"));
      for (int32_t v : shifts.back()) {
        if (v < 0 || v > 2 * pad) throw Error(sname + ": shift " + std::to_string(v) + " outside [0, " + std::to_string(2 * pad) + "]");
      }
    }
  }
  std::vector<std::pair<std::string, std::vector<float>>> rows;
  for (const char* n : {"batch.obs_abs", "batch.next_abs", "batch.exp_abs", "batch.discount", "noise.mix"}) {
    rows.emplace_back(n, read_f32(dir, n, {B}));
  }
  for (const char* n : {"batch.action", "batch.exp_action", "noise.target"}) rows.emplace_back(n, read_f32(dir, n, {B, A}));

  const auto stores = agent.stores();
  for (size_t i = 0; i < refs.size(); ++i) from_torch(*stores[static_cast<size_t>(refs[i].store)], refs[i], values[i].data());
  learn::DacAgent::BatchInputs in = agent.batch_inputs();
  const size_t frame = static_cast<size_t>(3 * H * W);
  std::vector<const uint8_t*> ptrs(static_cast<size_t>(B * Fs));
  for (size_t cam = 0; cam < tags.size(); ++cam) {
    for (int k = 0; k < 3; ++k) {
      const size_t at = cam * 3 + static_cast<size_t>(k);
      for (size_t i = 0; i < ptrs.size(); ++i) ptrs[i] = stacks[at].data() + i * frame;
      std::copy(shifts[at].begin(), shifts[at].end(), in.shifts[cam][k]);
      kernels::random_shift_u8(in.images[cam][k], ptrs.data(), in.shifts[cam][k], static_cast<int>(B),
                               static_cast<int>(Fs), static_cast<int>(H), static_cast<int>(W), pad);
    }
  }
  float* dst[8] = {in.obs_abs, in.next_abs, in.exp_abs, in.discount, in.mix, in.action, in.exp_action, in.eps_target};
  for (size_t i = 0; i < rows.size(); ++i) std::copy(rows[i].second.begin(), rows[i].second.end(), dst[i]);
  return update_index;
}

}  // namespace hands::tools
