# The install test: `cmake --install` into a fresh prefix, then, outside the tree,
#  1. the C example against the installed package with find_package(tomo) (tomo::c),
#  2. a C++ program the same way (tomo::engine),
#  3. the C example with `pkg-config --cflags --libs tomo`,
# each built and run; and the shared C library needs no other library of the project and
# exports the C interface only.
# and, with PYTHON and PYTHON_DIR (the site directory under the prefix), the Python module.
#   cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... [-DPYTHON=... -DPYTHON_DIR=...]
#         -P check_install.cmake
function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "install test: ${what} failed (${rc}):\n${out}${err}")
  endif()
  set(out "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)
run("cmake --install" ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})
foreach(f include/tomo/c_api/tomo_c.h include/tomo/engine/reconstructor.hpp
          include/tomo/core/geometry.hpp lib/libtomo_c.so lib/libtomo_engine.a bin/tomo
          lib/cmake/tomo/tomoConfig.cmake lib/cmake/tomo/tomoConfigVersion.cmake
          lib/pkgconfig/tomo.pc share/tomo/configs/small.yaml)
  if(NOT EXISTS ${prefix}/${f})
    message(FATAL_ERROR "install test: ${f} is not installed")
  endif()
endforeach()
if(EXISTS ${prefix}/include/tomo/preconditioners/half.hpp)
  message(FATAL_ERROR "install test: a private header (preconditioners/half.hpp) is installed")
endif()

# The shared library: a soname, the project's code inside, the C interface alone exported.
run("readelf -d" readelf -d ${prefix}/lib/libtomo_c.so)
if(NOT out MATCHES "SONAME[^\n]*libtomo_c\\.so\\.1")
  message(FATAL_ERROR "install test: libtomo_c.so has no soname libtomo_c.so.1:\n${out}")
endif()
if(out MATCHES "NEEDED[^\n]*tomo")
  message(FATAL_ERROR "install test: libtomo_c.so needs another library of the project:\n${out}")
endif()
run("nm -D" nm -D --defined-only ${prefix}/lib/libtomo_c.so)
string(REGEX MATCHALL "[^\n]+" symbols "${out}")
set(n_exported 0)
foreach(line IN LISTS symbols)
  if(line MATCHES " T ([A-Za-z_0-9]+)$")
    if(NOT CMAKE_MATCH_1 MATCHES "^tomo_")
      message(FATAL_ERROR "install test: libtomo_c.so exports ${CMAKE_MATCH_1}")
    endif()
    math(EXPR n_exported "${n_exported} + 1")
  endif()
endforeach()
if(n_exported LESS 20)
  message(FATAL_ERROR "install test: libtomo_c.so exports ${n_exported} functions")
endif()

set(example ${SOURCE_DIR}/tools/c_example/rtc_example.c)
foreach(project c cpp)
  run("configure the ${project} project" ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/install/${project}_project
      -B ${WORK_DIR}/${project} -DCMAKE_PREFIX_PATH=${prefix} -DTOMO_EXAMPLE_SOURCE=${example}
      -DCMAKE_BUILD_TYPE=Release)
  run("build the ${project} project" ${CMAKE_COMMAND} --build ${WORK_DIR}/${project} -j2)
endforeach()
run("the C example (find_package)" ${WORK_DIR}/c/rtc_example small 20)
message("C example (find_package): ${out}")
run("the C++ program (find_package)" ${WORK_DIR}/cpp/reconstruct)
message("C++ program (find_package): ${out}")

run("pkg-config" ${CMAKE_COMMAND} -E env PKG_CONFIG_PATH=${prefix}/lib/pkgconfig
    pkg-config --cflags --libs tomo)
string(STRIP "${out}" flags)
separate_arguments(flags UNIX_COMMAND "${flags}")
run("cc with pkg-config" cc -std=c99 ${example} ${flags} -lm -o ${WORK_DIR}/rtc_example_pc)
run("the C example (pkg-config)" ${CMAKE_COMMAND} -E env LD_LIBRARY_PATH=${prefix}/lib
    ${WORK_DIR}/rtc_example_pc small 20)
message("C example (pkg-config): ${out}")
# The Python module, when the build has it: imported from the installed site directory alone
# (no ';' in the code: the arguments pass through a CMake list).
if(PYTHON AND PYTHON_DIR)
  run("import the installed tomoao" ${CMAKE_COMMAND} -E env PYTHONPATH=${prefix}/${PYTHON_DIR}
      ${PYTHON} -c "print(__import__('tomoao').__file__, __import__('tomoao').Geometry('small').n_unknowns)")
  if(NOT out MATCHES "^${prefix}/${PYTHON_DIR}/tomoao")
    message(FATAL_ERROR "install test: tomoao imported from elsewhere: ${out}")
  endif()
  message("Python module (installed): ${out}")
endif()
message("install test: passed")
