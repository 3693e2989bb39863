cmake_minimum_required(VERSION 3.22)
# C is required: PCL's VTK dependency enables C-language checks on Debian 12.
project(mugshot VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(MUGSHOT_BUILD_TESTS "Build the tests" ON)
option(MUGSHOT_BUILD_BENCHMARKS "Build the benchmarks" ON)
set(MUGSHOT_SANITIZE "" CACHE STRING
    "Sanitizers to build with: empty, 'address,undefined' or 'thread'")

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

if(MUGSHOT_SANITIZE)
  add_compile_options(-fsanitize=${MUGSHOT_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=${MUGSHOT_SANITIZE})
  # Eigen turns its glibc "malloc is already aligned" shortcut off under
  # ASan and switches to its handmade aligned allocator; PCL's prebuilt
  # libraries use the shortcut. Inline Eigen code instantiated on both sides
  # would then free with the other side's scheme (ASan: bad-free inside
  # libpcl_sample_consensus). Keep our code on PCL's scheme.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  # -fsanitize=thread links every listed library, used or not; pcl_io then
  # drags in libOpenNI2, whose static destructors unlock destroyed mutexes,
  # and TSan fails every binary at exit (code 66). Link only what is used,
  # as the default build does.
  if(MUGSHOT_SANITIZE STREQUAL "thread")
    add_link_options(-Wl,--as-needed)
  endif()
endif()

# Where the real sensor data lives; tests skip when it is absent.
set(MUGSHOT_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the shared sensor data (pcl-scenes, mosd, vfh-kitchen)")

# --- Third-party packages, all from Debian 12 ---------------------------------
find_package(Threads REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(PCL 1.13 REQUIRED COMPONENTS common io features filters
             segmentation search kdtree sample_consensus surface)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)
pkg_check_modules(TIFF REQUIRED IMPORTED_TARGET libtiff-4)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Protobuf REQUIRED)      # FindProtobuf module
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)

# PCL exports its include dirs and definitions as variables, not targets; wrap
# them once so the folders below link one imported target.
add_library(mugshot_pcl INTERFACE)
target_include_directories(mugshot_pcl SYSTEM INTERFACE ${PCL_INCLUDE_DIRS})
target_compile_definitions(mugshot_pcl INTERFACE ${PCL_DEFINITIONS})
target_link_libraries(mugshot_pcl INTERFACE ${PCL_LIBRARIES})
add_library(mugshot::pcl ALIAS mugshot_pcl)

# FLANN: use the FLANN::FLANN target PCL's config defines. Debian's flann.pc
# "Requires: hdf5", which drags in an OpenMPI hdf5 that is not on the linker
# path; mugshot never uses FLANN's HDF5 I/O.
if(NOT TARGET FLANN::FLANN)
  message(FATAL_ERROR "PCL did not define FLANN::FLANN")
endif()
# PCL's kdtree/search targets copy those pkg-config names (hdf5, mpi) into
# their link interfaces too; strip them everywhere.
foreach(_t FLANN::FLANN ${PCL_LIBRARIES})
  if(TARGET ${_t})
    get_target_property(_libs ${_t} INTERFACE_LINK_LIBRARIES)
    if(_libs)
      list(FILTER _libs EXCLUDE REGEX "^(hdf5|mpi)$")
      set_property(TARGET ${_t} PROPERTY INTERFACE_LINK_LIBRARIES "${_libs}")
    endif()
  endif()
endforeach()
add_library(mugshot_flann INTERFACE)
target_link_libraries(mugshot_flann INTERFACE FLANN::FLANN)
add_library(mugshot::flann ALIAS mugshot_flann)
# Old spelling, kept so in-flight CMakeLists keep configuring.
add_library(PkgConfig::FLANN INTERFACE IMPORTED)
target_link_libraries(PkgConfig::FLANN INTERFACE FLANN::FLANN)

add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(db)
add_subdirectory(client)
add_subdirectory(server)

if(MUGSHOT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
