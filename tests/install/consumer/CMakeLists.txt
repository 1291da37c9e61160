# A project outside the tree that uses an installed denoise through find_package.
cmake_minimum_required(VERSION 3.20)
project(denoise_consumer LANGUAGES C)
find_package(denoise 0.1 REQUIRED)
add_executable(consumer main.c)
target_link_libraries(consumer PRIVATE denoise::denoise)
set_target_properties(consumer PROPERTIES C_STANDARD 99)
