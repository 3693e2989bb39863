# mugshot::sim - the virtual RGB-D sensor (issue 4).
add_library(mugshot_sim
  src/sim.cc
)
add_library(mugshot::sim ALIAS mugshot_sim)
target_include_directories(mugshot_sim PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(mugshot_sim PUBLIC mugshot::core)
target_compile_options(mugshot_sim PRIVATE -Wall -Wextra)
