find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)

# tomo: one program, one subcommand per tool.
add_executable(tomo tomo/main.cpp tomo/info.cpp)
target_link_libraries(tomo PRIVATE tomo_operators CLI11::CLI11 nlohmann_json::nlohmann_json
                      tomo_warnings)
