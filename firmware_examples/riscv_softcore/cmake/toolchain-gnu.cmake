# RV32 with riscv64-unknown-elf-gcc:
#   cmake -DCMAKE_TOOLCHAIN_FILE=cmake/toolchain-gnu.cmake [-DYK_ARCH=rv32imac]
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR riscv32)
set(CMAKE_C_COMPILER riscv64-unknown-elf-gcc)
set(CMAKE_ASM_COMPILER riscv64-unknown-elf-gcc)
set(YK_ARCH rv32imf CACHE STRING "rv32imf (F unit) or rv32imac (float32 in software)")
if(YK_ARCH STREQUAL "rv32imf")
  set(_yk_arch "-march=rv32imf -mabi=ilp32f")
elseif(YK_ARCH STREQUAL "rv32imac")
  set(_yk_arch "-march=rv32imac -mabi=ilp32")
else()
  message(FATAL_ERROR "YK_ARCH must be rv32imf or rv32imac, not '${YK_ARCH}'")
endif()
# the exact multilib spellings: rv32imf_zicsr would pick the rv64 libgcc; the 2.2 ISA spec
# still counts the CSR instructions as part of the base ISA
set(CMAKE_C_FLAGS_INIT "${_yk_arch} -misa-spec=2.2 -fno-tree-loop-distribute-patterns")
set(CMAKE_ASM_FLAGS_INIT "${_yk_arch} -misa-spec=2.2")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-nostdlib -nostartfiles")
set(CMAKE_C_STANDARD_LIBRARIES "-lgcc")
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
