// tomo: the command-line front end of the tomography engine.
#include <iostream>

#include "tools/tomo/command.hpp"

int main(int argc, char** argv) {
  CLI::App app{"tomo: matrix-free multi time-step tomographic reconstruction"};
  app.require_subcommand(1);
  int exit_code = 0;
  tomo::cli::add_info(app, exit_code);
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
