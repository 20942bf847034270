# Bare-metal Cortex-M4F firmware around a generated regulator.
#
#   ykgen generate strut -o ../../out/strut
#   make GEN=../../out/strut                      # zig's clang (pip install ziglang)
#   make GEN=../../out/strut TOOLCHAIN=gnu        # arm-none-eabi-gcc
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
TOOLCHAIN ?= zig
PYTHON ?= python3
BUILD ?= build

ifeq ($(TOOLCHAIN),zig)
CC = $(PYTHON) -m ziglang cc
ARCHFLAGS = -target thumb-freestanding-eabihf -mcpu=cortex_m4+vfp4d16sp -mfloat-abi=hard
# zig links its own compiler_rt; it keeps it in this cache (about 5 s the first time)
export ZIG_GLOBAL_CACHE_DIR ?= $(HOME)/.cache/ykgen-zig
LDLIBS =
else ifeq ($(TOOLCHAIN),gnu)
CC = arm-none-eabi-gcc
ARCHFLAGS = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# gcc would turn copy loops into memcpy calls, which a -nostdlib link lacks
TOOLFLAGS = -fno-tree-loop-distribute-patterns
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
LDFLAGS = -T cortex_m4f.ld -Wl,-e,Reset_Handler $(LDFLAGS_TOOL)

OBJS = $(BUILD)/app.o $(BUILD)/bsp_sim.o $(BUILD)/startup.o $(BUILD)/gen_$(NAME).o

all: $(BUILD)/firmware.elf

$(BUILD)/firmware.elf: $(OBJS) cortex_m4f.ld
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(LDFLAGS) $(OBJS) $(LDLIBS) -o $@

$(BUILD)/%.o: %.c bsp.h $(GEN)/$(NAME).h | $(BUILD)
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(CPPFLAGS) -c $< -o $@

$(BUILD)/gen_$(NAME).o: $(GEN)/$(NAME).c $(GEN)/$(NAME).h $(wildcard $(GEN)/ykrt*.h) | $(BUILD)
	$(CC) $(ARCHFLAGS) $(CFLAGS) $(CPPFLAGS) -c $< -o $@

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)

.PHONY: all clean
