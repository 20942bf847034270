# Bare-metal RV32 soft-core firmware around a generated regulator.
#
#   ykgen generate strut -o ../../out/strut
#   make GEN=../../out/strut                          # RV32IMF, F unit (float32 in hardware)
#   make GEN=../../out/strut ARCH=rv32imac            # RV32IMAC, float32 in software
#   make GEN=../../out/strut TOOLCHAIN=gnu            # riscv64-unknown-elf-gcc
#
# The image is $(BUILD)/firmware.elf; `ykgen pil` builds the same sources the same way and
# runs them against the simulated plant.

NAME ?= $(basename $(notdir $(wildcard $(GEN)/*.json)))
UNAME = $(shell echo '$(NAME)' | tr a-z A-Z)
ifneq ($(MAKECMDGOALS),clean)
ifeq ($(GEN),)
$(error set GEN to a directory written by `ykgen generate`, e.g. make GEN=../../out/strut)
endif
ifneq ($(words $(NAME)),1)
$(error GEN=$(GEN) must hold exactly one NAME.json, as `ykgen generate` writes)
endif
endif
ARCH ?= rv32imf
TOOLCHAIN ?= zig
PYTHON ?= python3
BUILD ?= build/$(ARCH)

ifeq ($(TOOLCHAIN),zig)
CC = $(PYTHON) -m ziglang cc
ZIG_rv32imf = -target riscv32-freestanding -mcpu=generic_rv32+m+f -mabi=ilp32f
ZIG_rv32imac = -target riscv32-freestanding -mcpu=generic_rv32+m+a+c -mabi=ilp32
ARCHFLAGS = $(or $(ZIG_$(ARCH)),$(error ARCH must be rv32imf or rv32imac, not '$(ARCH)'))
# zig links its own compiler_rt (the soft-float helpers on RV32IMAC) and caches it here
export ZIG_GLOBAL_CACHE_DIR ?= $(HOME)/.cache/ykgen-zig
LDLIBS =
else ifeq ($(TOOLCHAIN),gnu)
CC = riscv64-unknown-elf-gcc
# the exact multilib spellings: rv32imf_zicsr would pick the rv64 libgcc
GNU_rv32imf = -march=rv32imf -mabi=ilp32f
GNU_rv32imac = -march=rv32imac -mabi=ilp32
ARCHFLAGS = $(or $(GNU_$(ARCH)),$(error ARCH must be rv32imf or rv32imac, not '$(ARCH)'))
# GCC 12 follows the 2019 ISA spec, where the CSR instructions (start.S, bsp_sim.c) are the
# separate Zicsr extension; naming it in -march would pick the wrong multilib
TOOLFLAGS = -fno-tree-loop-distribute-patterns -misa-spec=2.2
LDFLAGS_TOOL = -nostdlib -nostartfiles
LDLIBS = -lgcc
else
$(error TOOLCHAIN must be zig or gnu, not '$(TOOLCHAIN)')
endif

# Bit-exactness with the Python reference: no contraction into FMA, no fast-math.
CFLAGS = -std=c99 -O2 -ffp-contract=off -fno-fast-math -ffreestanding -fno-builtin \
         -fno-unwind-tables -fno-asynchronous-unwind-tables -Wall -Wextra $(TOOLFLAGS)
CPPFLAGS = -I. -I$(GEN) -DYK_NAME=$(NAME) -DYK_UNAME=$(UNAME) -DYK_HEADER='"$(NAME).h"'
# a q31 regulator exchanges words with the converters (bsp.h)
ifneq ($(shell grep -c 'typedef int32_t' $(GEN)/$(NAME).h 2>/dev/null),0)
CPPFLAGS += -DBSP_Q31
endif
LDFLAGS = -T riscv_softcore.ld -Wl,-e,_start $(LDFLAGS_TOOL)

OBJS = $(BUILD)/start.o $(BUILD)/app.o $(BUILD)/bsp_sim.o $(BUILD)/gen_$(NAME).o

all: $(BUILD)/firmware.elf

$(BUILD)/firmware.elf: $(OBJS) riscv_softcore.ld
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(LDFLAGS) $(OBJS) $(LDLIBS) -o $@

$(BUILD)/start.o: start.S | $(BUILD)
	$(CC) $(ARCHFLAGS) $(TOOLFLAGS) -c $< -o $@

$(BUILD)/%.o: %.c bsp.h $(GEN)/$(NAME).h | $(BUILD)
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(CPPFLAGS) -c $< -o $@

$(BUILD)/gen_$(NAME).o: $(GEN)/$(NAME).c $(GEN)/$(NAME).h $(wildcard $(GEN)/ykrt*.h) | $(BUILD)
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(CPPFLAGS) -c $< -o $@

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)

.PHONY: all clean
