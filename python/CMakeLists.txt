# tomoao: the Python module (pybind11, numpy), built when both are there (Debian's
# pybind11-dev, python3-pybind11, python3-numpy). Importable from the build tree
# (PYTHONPATH=<build>/python) and installed into TOMO_PYTHON_INSTALL_DIR under the prefix.
#
# Debian's python3-* packages serve the system interpreter: when the python3 first on PATH
# (a pyenv or conda one) has no numpy, the system's is taken. Python_EXECUTABLE chooses another.
if(NOT DEFINED Python_EXECUTABLE)
  find_program(TOMO_PATH_PYTHON python3)
  foreach(candidate ${TOMO_PATH_PYTHON} /usr/bin/python3)
    if(EXISTS ${candidate})
      execute_process(COMMAND ${candidate} -c "import numpy" RESULT_VARIABLE no_numpy
                      OUTPUT_QUIET ERROR_QUIET)
      if(no_numpy EQUAL 0)
        set(Python_EXECUTABLE ${candidate})
        break()
      endif()
    endif()
  endforeach()
endif()
find_package(Python 3.9 COMPONENTS Interpreter Development.Module NumPy)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT TARGET tomo_summaries)
  message(STATUS "tomoao (Python module) not built: it needs the tools (TOMO_BUILD_TOOLS)")
  return()
endif()
if(NOT Python_NumPy_FOUND OR NOT pybind11_FOUND)
  message(STATUS "tomoao (Python module) not built: needs pybind11 and numpy "
                 "(scripts/setup.sh installs them)")
  return()
endif()

pybind11_add_module(tomoao MODULE NO_EXTRAS tomoao.cpp)  # no LTO: link time, not speed, is what it would cost
target_link_libraries(tomoao PRIVATE tomo_engine tomo_sim tomo_io tomo_summaries
                      $<BUILD_INTERFACE:tomo_warnings>)
set_target_properties(tomoao PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set(TOMO_PYTHON_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/python3/dist-packages CACHE STRING
    "where cmake --install puts the Python module, relative to the prefix")
install(TARGETS tomoao LIBRARY DESTINATION ${TOMO_PYTHON_INSTALL_DIR})
set(TOMO_PYTHON ${Python_EXECUTABLE} PARENT_SCOPE)
