# Cortex-M4F with zig's clang (pip install ziglang): cmake -DCMAKE_TOOLCHAIN_FILE=cmake/toolchain-zig.cmake
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER ${CMAKE_CURRENT_LIST_DIR}/zig-cc)
set(CMAKE_AR ${CMAKE_CURRENT_LIST_DIR}/zig-ar CACHE FILEPATH "")
set(CMAKE_RANLIB ${CMAKE_CURRENT_LIST_DIR}/zig-ranlib CACHE FILEPATH "")
# the plain cortex_m4 CPU has no FPU in zig: name the single-precision unit
set(CMAKE_C_FLAGS_INIT "-target thumb-freestanding-eabihf -mcpu=cortex_m4+vfp4d16sp -mfloat-abi=hard")
# a test program cannot link without the firmware's linker script
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
