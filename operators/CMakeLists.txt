# tomo_operators: matrix-free operators built from the geometry.
add_library(tomo_operators ray_trace.cpp sh_gradient.cpp noise_weight.cpp laplacian.cpp
            forward_model.cpp normal_operator.cpp)
target_link_libraries(tomo_operators PUBLIC tomo_core OpenMP::OpenMP_CXX PRIVATE tomo_warnings)
