#include "tools/cameras.hpp"

#include <sstream>

#include "core/error.hpp"

namespace hands::tools {

std::vector<int> parse_cameras(const mjModel* m, const std::string& key, const std::string& list) {
  std::vector<int> ids;
  std::stringstream ss(list);
  std::string name;
  while (std::getline(ss, name, ',')) {
    const std::string model_name = name == "3'" ? "3p" : name;
    const int id = mj_name2id(m, mjOBJ_CAMERA, model_name.c_str());
    if (id < 0) throw ArgError(key, "unknown camera '" + name + "' (cameras: h, 3, 3')");
    ids.push_back(id);
  }
  if (ids.empty()) throw ArgError(key, "no camera given");
  return ids;
}

}  // namespace hands::tools
