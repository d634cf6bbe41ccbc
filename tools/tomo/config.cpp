// tomo config: the resolved configuration as YAML, the file or preset with every --set
// override applied and every default filled in (core/config.hpp, resolved_yaml). Fed back to
// tomo (as a file) it gives the same geometry and atmosphere, bit for bit.
#include <cstdio>

#include "tools/tomo/command.hpp"

namespace tomo::cli {
namespace {

struct ConfigOptions {
  CommonOptions common;
};

int run_config(const ConfigOptions& o) {
  const Configuration c = o.common.load_all();
  if (o.common.json) {
    nlohmann::json j;
    j["config"] = c.geometry.name();
    print_json(j, o.common);
    return 0;
  }
  std::fputs(o.common.resolved.c_str(), stdout);
  return 0;
}

void add_config(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<ConfigOptions>();
  CLI::App* sub = app.add_subcommand(
      "config", "print the resolved configuration (YAML): overrides applied, defaults filled in");
  o->common.add_to(*sub);
  sub->callback([o, &exit_code] { exit_code = run_config(*o); });
}
const bool registered = register_subcommand(&add_config);

}  // namespace
}  // namespace tomo::cli
