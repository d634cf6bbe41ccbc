# tomo_operators: the matrix-free operators built from the geometry (ray tracing, SH gradient,
# noise weights, Laplacian regulariser, the stacked measurement model and the normal operator).
tomo_add_layer(tomo_operators
  SOURCES ray_trace.cpp sh_gradient.cpp noise_weight.cpp laplacian.cpp forward_model.cpp
          normal_operator.cpp frame_weights.cpp data_term.cpp
  HEADERS linear_operator.hpp ray_trace.hpp sh_gradient.hpp noise_weight.hpp laplacian.hpp
          forward_model.hpp frame_weights.hpp data_term.hpp normal_operator.hpp
  LAYERS tomo_core)
target_link_libraries(tomo_operators PUBLIC OpenMP::OpenMP_CXX)
