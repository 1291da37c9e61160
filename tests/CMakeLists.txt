# Tests: doctest executables run by CTest, plus the C99 API test.
find_path(DOCTEST_INCLUDE_DIR doctest/doctest.h REQUIRED)

# dn_add_test(NAME SOURCES... LIBS...): a doctest executable built at -O2, registered with CTest.
function(dn_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${PROJECT_SOURCE_DIR}/tests/doctest_main.cpp ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${DOCTEST_INCLUDE_DIR} ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${T_LIBS})
  target_compile_options(${name} PRIVATE -O2)
  add_test(NAME ${name} COMMAND ${name})
endfunction()

add_subdirectory(render)
add_subdirectory(envs)
add_subdirectory(api)
add_subdirectory(abi)
add_subdirectory(install)
add_subdirectory(train)
add_subdirectory(nn)
add_subdirectory(model)
add_subdirectory(agent)
add_subdirectory(analysis)
add_subdirectory(cli)
