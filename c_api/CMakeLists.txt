# tomo_c: the C interface (c_api/tomo_c.h) over the real-time reconstructor, for RTCs in C.
tomo_add_layer(tomo_c
  SOURCES c_api.cpp
  HEADERS tomo_c.h
  LAYERS tomo_engine tomo_preconditioners tomo_operators tomo_fft tomo_core)
