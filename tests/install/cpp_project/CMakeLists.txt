# A C++ program built outside the tree against the installed package (find_package).
cmake_minimum_required(VERSION 3.25)
project(tomo_cpp_user LANGUAGES CXX)
find_package(tomo 0.1 REQUIRED)
add_executable(reconstruct main.cpp)
target_link_libraries(reconstruct PRIVATE tomo::engine)
