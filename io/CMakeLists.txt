# tomo_io: FITS files on cfitsio (Debian's libcfitsio-dev), for the tools and the Python module.
# The engine does not depend on it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CFITSIO REQUIRED IMPORTED_TARGET cfitsio)
tomo_add_layer(tomo_io
  SOURCES fits.cpp telemetry_files.cpp
  HEADERS fits.hpp telemetry_files.hpp
  LAYERS tomo_core)
target_link_libraries(tomo_io PRIVATE PkgConfig::CFITSIO)
