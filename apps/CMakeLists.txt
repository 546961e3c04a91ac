# The command line: the commands as a library (atnet_cli, also linked by fuzz/fuzz_cli) and the
# binary, which is only main().
add_library(atnet_cli STATIC
  atnet/cli.cpp
  atnet/args.cpp
  atnet/common.cpp
  atnet/commands.cpp
  atnet/cmd_solve.cpp
  atnet/cmd_certify.cpp
  atnet/cmd_mc.cpp
  atnet/cmd_draw.cpp
  atnet/cmd_plan.cpp
  atnet/cmd_replay.cpp
  atnet/cmd_calibrate.cpp
  atnet/serve_exec.cpp
  atnet/svg.cpp
  atnet/report.cpp
  atnet/reduction_report.cpp
)
target_include_directories(atnet_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/atnet)
target_link_libraries(atnet_cli PUBLIC atnet::graph_tasks Threads::Threads)
target_compile_options(atnet_cli PRIVATE ${ATNET_WARNINGS})

# The program. Its numerical libraries (Ceres, glog, gflags, SuiteSparse, LAPACK/BLAS on ATLAS and
# the Fortran runtime) are linked from their static archives where the system has them all:
# loading the 26 shared libraries they bring took 8 of the 10.7 ms that `atnet --version` took on
# this project's machine (kernel mappings and symbol lookup), a third of a whole solve of a small log
# (bench/versus_g2o). The libraries, the Python module and the tests link them as shared libraries.
option(ATNET_STATIC_NUMERICS "Link the atnet program with static numerical libraries where available" ON)
add_library(atnet_main OBJECT atnet/main.cpp)
target_link_libraries(atnet_main PRIVATE atnet_cli)  # (its usage requirements: headers)
target_compile_options(atnet_main PRIVATE ${ATNET_WARNINGS})
add_executable(atnet $<TARGET_OBJECTS:atnet_main>)
set(atnet_static_archives)
# (Not with the sanitizers or the fuzzers: their runtimes replace the allocator and the C++
# runtime's operator new, which a static C++ runtime would shadow.)
if(ATNET_STATIC_NUMERICS AND NOT ATNET_SANITIZE AND NOT ATNET_FUZZ)
  # In link order: each archive before the ones it needs.
  set(atnet_ceres_archives)
  if(ATNET_HAVE_CERES)
    set(atnet_ceres_archives ceres glog gflags)
  endif()
  foreach(name ${atnet_ceres_archives} cholmod amd camd ccolamd colamd suitesparseconfig cxsparse
               lapack f77blas cblas atlas)
    find_library(ATNET_STATIC_${name} NAMES lib${name}.a)
    if(NOT ATNET_STATIC_${name})
      set(atnet_static_archives)
      message(STATUS "atnet: no static lib${name}.a: the atnet program links shared libraries")
      break()
    endif()
    list(APPEND atnet_static_archives ${ATNET_STATIC_${name}})
  endforeach()
  foreach(name gfortran quadmath gomp)
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=lib${name}.a
                    OUTPUT_VARIABLE archive OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(atnet_static_archives AND IS_ABSOLUTE "${archive}" AND EXISTS "${archive}")
      list(APPEND atnet_static_archives ${archive})
    elseif(atnet_static_archives)
      message(STATUS "atnet: no static lib${name}.a: the atnet program links shared libraries")
      set(atnet_static_archives)
    endif()
  endforeach()
  # No static archive of METIS, and glog's unwinder is built without PIC: shared, both.
  find_library(ATNET_SHARED_metis NAMES metis libmetis.so.5)
  set(atnet_unwind)  # (glog's, so only with Ceres)
  if(ATNET_HAVE_CERES)
    find_library(ATNET_SHARED_unwind NAMES unwind libunwind.so.8)
    set(atnet_unwind ${ATNET_SHARED_unwind})
  endif()
  if(atnet_static_archives AND (NOT ATNET_SHARED_metis OR (ATNET_HAVE_CERES AND NOT atnet_unwind)))
    message(STATUS "atnet: METIS or libunwind not found: the atnet program links shared libraries")
    set(atnet_static_archives)
  endif()
endif()
if(atnet_static_archives)
  message(STATUS "atnet: the atnet program links static numerical libraries")
  # The project's own libraries by file, in dependency order, then the archives: CMake's
  # transitive linking would put the shared CHOLMOD, LAPACK and glog first.
  target_link_libraries(atnet PRIVATE
    $<TARGET_FILE:atnet_cli> $<TARGET_FILE:graph_tasks> $<TARGET_FILE:graph_io>
    $<$<BOOL:${ATNET_HAVE_CERES}>:$<TARGET_FILE:graph_ceres>> $<TARGET_FILE:graph>
    $<TARGET_FILE:at> ${atnet_static_archives} ${ATNET_SHARED_metis} ${atnet_unwind}
    Threads::Threads ${CMAKE_DL_LIBS} rt m)
  add_dependencies(atnet atnet_cli graph_tasks graph_io graph at)
  if(ATNET_HAVE_CERES)
    add_dependencies(atnet graph_ceres)
  endif()
  # The C++ runtime too: resolving the program's thousands of libstdc++ symbols was most of
  # the dynamic loader's share of a start.
  target_link_options(atnet PRIVATE -static-libstdc++ -static-libgcc)
else()
  target_link_libraries(atnet PRIVATE atnet_cli)
endif()
install(TARGETS atnet RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# atnet-serve: the map service's program, which `atnet serve` runs (cmd_serve.cpp says why it is
# separate). Linked with the shared libraries, the HTTP library's among them.
add_executable(atnet-serve atnet/serve_program.cpp atnet/cmd_serve.cpp)
target_link_libraries(atnet-serve PRIVATE atnet_cli atnet::service_http)
target_compile_options(atnet-serve PRIVATE ${ATNET_WARNINGS})
add_dependencies(atnet atnet-serve)  # (built together: atnet serve needs it beside atnet)
install(TARGETS atnet-serve RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
