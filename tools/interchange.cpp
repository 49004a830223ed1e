#include "tools/interchange.hpp"

#include <nlohmann/json.hpp>

#include <cstring>
#include <filesystem>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/npy.hpp"

namespace hands::tools {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kFormat = "hands-drqv2-params-1";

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
    const learn::Encoder& enc = agent.encoder(c);
    const auto& convs = enc.convs();
    for (size_t l = 0; l < convs.size(); ++l) {
      const auto& d = convs[l].dims;
      const std::string p = names[c] + ".convs." + std::to_string(2 * l);
      TensorRef w = tensor(p + ".weight", c, convs[l].w, {d.cout, d.cin, 3, 3}, TensorRef::Layout::Conv);
      w.cin = d.cin;
      w.cout = d.cout;
      out.push_back(w);
      out.push_back(tensor(p + ".bias", c, convs[l].b, {d.cout}));
    }
    const learn::Trunk& t = agent.trunk(c);
    const auto& last = convs.back().dims;
    TensorRef w = tensor(names[c] + ".trunk.0.weight", c, t.fc().w, {t.width(), t.in_dim()},
                         TensorRef::Layout::TrunkWeight);
    w.oh = last.oh;
    w.ow = last.ow;
    w.maps = last.cout;
    out.push_back(w);
    out.push_back(tensor(names[c] + ".trunk.0.bias", c, t.fc().b, {t.width()}));
    out.push_back(tensor(names[c] + ".trunk.1.weight", c, t.gamma(), {t.width()}));
    out.push_back(tensor(names[c] + ".trunk.1.bias", c, t.beta(), {t.width()}));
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

}  // namespace hands::tools
