# The C example, built outside the tree against the installed package (find_package).
cmake_minimum_required(VERSION 3.25)
project(tomo_c_user LANGUAGES C)
find_package(tomo 0.1 REQUIRED)
add_executable(rtc_example ${TOMO_EXAMPLE_SOURCE})
set_target_properties(rtc_example PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_link_libraries(rtc_example PRIVATE tomo::c m)
