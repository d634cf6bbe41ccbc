// tomo: the command-line front end of the tomography engine.
#include <algorithm>
#include <iostream>

#include "core/version.hpp"
#include "tools/tomo/command.hpp"

namespace tomo::cli {
namespace {
std::vector<AddSubcommand>& registry() {
  static std::vector<AddSubcommand> r;
  return r;
}
}  // namespace
bool register_subcommand(AddSubcommand add) {
  registry().push_back(add);
  return true;
}
const std::vector<AddSubcommand>& subcommands() { return registry(); }
void print_json(const nlohmann::json& j) {
  nlohmann::json out = j;
  out["version"] = version();
  out["commit"] = commit();
  std::cout << out.dump(2) << "\n";
}
void print_json(const nlohmann::json& j, const CommonOptions& common) {
  nlohmann::json out = j;
  if (!common.resolved.empty()) out["resolved_config"] = common.resolved;
  print_json(out);
}

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const double pos = p * double(v.size() - 1);
  const auto i = static_cast<std::size_t>(pos);
  const double f = pos - double(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v.back();
}

nlohmann::json latency_summary(const std::vector<double>& latency) {
  return {{"median", percentile(latency, 0.5)},
          {"p99", percentile(latency, 0.99)},
          {"p999", percentile(latency, 0.999)},
          {"max", *std::max_element(latency.begin(), latency.end())}};
}
}  // namespace tomo::cli

int main(int argc, char** argv) {
  CLI::App app{"tomo: matrix-free multi time-step tomographic reconstruction"};
  // project()'s version and the commit of the build
  app.set_version_flag("--version",
                       std::string("tomo ") + tomo::version() + " (commit " + tomo::commit() + ")");
  app.require_subcommand(1);
  int exit_code = 0;
  for (tomo::cli::AddSubcommand add : tomo::cli::subcommands()) add(app, exit_code);
  // A first argument that is no option and no subcommand: name it and the subcommands.
  const std::vector<CLI::App*> subs = app.get_subcommands([](CLI::App*) { return true; });
  const auto known = [&subs](const std::string& name) {
    return std::any_of(subs.begin(), subs.end(),
                       [&name](CLI::App* sub) { return sub->check_name(name); });
  };
  if (argc > 1 && argv[1][0] != '-' && !known(argv[1])) {
    std::string names;
    for (CLI::App* sub : subs) names += (names.empty() ? "" : ", ") + sub->get_name();
    std::cerr << "tomo: unknown subcommand '" << argv[1] << "' (the subcommands: " << names
              << "; tomo --help says what each does)\n";
    return static_cast<int>(CLI::ExitCodes::ExtrasError);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const tomo::ConfigError& e) {
    std::cerr << "tomo: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "tomo: error: " << e.what() << "\n";
    return 1;
  }
  return exit_code;
}
