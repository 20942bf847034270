# Bare-metal RV32 soft-core firmware around a generated regulator, with CMake:
#   cmake -S . -B build -DYK_GEN=/abs/path/out/strut -DCMAKE_TOOLCHAIN_FILE=cmake/toolchain-zig.cmake
#         [-DYK_ARCH=rv32imac]
#   cmake --build build          # build/firmware.elf
# (cmake/toolchain-gnu.cmake for riscv64-unknown-elf-gcc.) The Makefile builds the same image.
cmake_minimum_required(VERSION 3.16)
project(ykgen_riscv_softcore C ASM)

set(YK_GEN "" CACHE PATH "a directory written by `ykgen generate`")
file(GLOB _yk_json "${YK_GEN}/*.json")
list(LENGTH _yk_json _yk_n)
if(NOT _yk_n EQUAL 1)
  message(FATAL_ERROR "set YK_GEN to a directory written by `ykgen generate` (one NAME.json in it)")
endif()
get_filename_component(YK_NAME "${_yk_json}" NAME_WE)
string(TOUPPER "${YK_NAME}" YK_UNAME)

# Before the regulator's library is defined, so that it is compiled with them too.
# Bit-exactness with the Python reference: no contraction into FMA, no fast-math.
# (C only: start.S is preprocessed assembly)
add_compile_options("$<$<COMPILE_LANGUAGE:C>:-std=c99;-O2;-ffp-contract=off;-fno-fast-math;-ffreestanding;-fno-builtin>"
                    "$<$<COMPILE_LANGUAGE:C>:-fno-unwind-tables;-fno-asynchronous-unwind-tables;-Wall;-Wextra>")
include("${YK_GEN}/${YK_NAME}.cmake")

add_executable(firmware.elf start.S app.c bsp_sim.c)
target_include_directories(firmware.elf PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(firmware.elf PRIVATE YK_NAME=${YK_NAME} YK_UNAME=${YK_UNAME} YK_HEADER="${YK_NAME}.h")
# a q31 regulator exchanges words with the converters (bsp.h)
file(STRINGS "${YK_GEN}/${YK_NAME}.h" _yk_q31 REGEX "typedef int32_t")
if(_yk_q31)
  target_compile_definitions(firmware.elf PRIVATE BSP_Q31)
endif()
target_link_libraries(firmware.elf PRIVATE ${YK_NAME})
# zig builds its compiler_rt (the soft-float helpers) with the link step's flags
target_link_options(firmware.elf PRIVATE -O2 -fno-unwind-tables -fno-asynchronous-unwind-tables)
target_link_options(firmware.elf PRIVATE -T ${CMAKE_CURRENT_SOURCE_DIR}/riscv_softcore.ld -Wl,-e,_start)
set_target_properties(firmware.elf PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/riscv_softcore.ld)
