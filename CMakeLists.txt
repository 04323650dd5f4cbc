# wbik's compiled kernel (wbik._kernel): optional. Without a C++ compiler, or with
# -DWBIK_KERNEL=OFF, the package installs as pure Python and runs its reference path.
cmake_minimum_required(VERSION 3.18)
project(wbik LANGUAGES NONE)

option(WBIK_KERNEL "build the compiled tick kernel" ON)
include(CheckLanguage)
check_language(CXX)

# The robot registry and the example stacks ship inside the wheel (from a checkout they are
# read from the top-level folders, see wbik.resources).
install(DIRECTORY robots/ DESTINATION wbik/_data/robots)
install(DIRECTORY configs/ DESTINATION wbik/_data/configs)

if(NOT WBIK_KERNEL)
  message(STATUS "wbik: compiled kernel disabled (WBIK_KERNEL=OFF): pure-Python install")
  return()
endif()
if(NOT CMAKE_CXX_COMPILER)
  message(WARNING "wbik: no C++ compiler found: pure-Python install, without the kernel")
  return()
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

# Pinocchio, Boost and the rest come from the pin wheel's cmeel prefix (on CMAKE_PREFIX_PATH,
# set by wbik's build requirements: pin, cmeel-eigen, cmeel-urdfdom-headers).
find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)
find_package(pinocchio CONFIG REQUIRED)
set(WBIK_PY_VERSION "${Python_VERSION_MAJOR}${Python_VERSION_MINOR}")
# Boost.Python: the pin wheel's own (its CMake variant check rejects release builds here)
find_library(WBIK_BOOST_PYTHON NAMES boost_python${WBIK_PY_VERSION}
             PATHS "${CMEEL_PREFIX}/lib" NO_DEFAULT_PATH REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -c "import pinocchio; print(pinocchio.__version__)"
                OUTPUT_VARIABLE WBIK_PIN_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE)

# NOMINSIZE: nanobind would build the module with -Os, several times slower here
nanobind_add_module(_kernel NB_STATIC NOMINSIZE NOSTRIP src/kernel/kernel.cpp)
target_link_libraries(_kernel PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_collision
                      "${WBIK_BOOST_PYTHON}"
                      ${CMAKE_DL_LIBS})
target_compile_definitions(_kernel PRIVATE WBIK_PIN_VERSION="${WBIK_PIN_VERSION}")
# At run time Pinocchio's libraries are those of the installed pin wheel (already loaded by
# `import pinocchio`; the rpath finds them beside it otherwise).
set_target_properties(_kernel PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
install(TARGETS _kernel LIBRARY DESTINATION wbik)
