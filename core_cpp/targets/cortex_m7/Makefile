# Cross build of the processor-in-the-loop image (docs/pil.md). Driven by tools/pil.py:
#   make -C core_cpp/targets/cortex_m7 BUILD=<dir> GOLDEN_DIR=<dir holding pil_golden.h>
# It compiles the flight-core sources themselves (no copies) for a Cortex-M7 with the
# double-precision FPU, hard-float ABI, and the host build's FP contraction rule.
BUILD ?= build
GOLDEN_DIR ?= $(BUILD)
ROOT := ../..
CROSS ?= arm-none-eabi-
CC := $(CROSS)gcc
CXX := $(CROSS)g++
SIZE := $(CROSS)size
EIGEN_INC ?= /usr/include/eigen3

ARCH := -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard
OPT := -O2 -ffp-contract=off -ffunction-sections -fdata-sections
WARN := -Wall -Wextra
CXXFLAGS := $(ARCH) $(OPT) $(WARN) -std=c++17 -fno-exceptions -fno-rtti \
  -fno-threadsafe-statics -I$(ROOT)/include -I$(EIGEN_INC) -I. -I$(GOLDEN_DIR)
CFLAGS := $(ARCH) $(OPT) $(WARN) -std=c11
LDFLAGS := $(ARCH) --specs=nano.specs --specs=rdimon.specs -nostartfiles -T pil.ld \
  -Wl,--gc-sections -Wl,-Map=$(BUILD)/pil.map

FLIGHT_SRC := lstm_fixed fixed_point flight_blob crc32 status
OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(FLIGHT_SRC))) $(BUILD)/pil_main.o $(BUILD)/startup.o

.PHONY: all clean
all: $(BUILD)/pil.elf

$(BUILD):
	mkdir -p $@

$(BUILD)/%.o: $(ROOT)/src/%.cpp | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_main.o: pil_main.cpp pil_case.hpp $(GOLDEN_DIR)/pil_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/startup.o: startup.c | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/pil.elf: $(OBJS) pil.ld
	$(CXX) $(LDFLAGS) $(OBJS) -o $@
	$(SIZE) -A $@ > $(BUILD)/pil.size

clean:
	rm -rf $(BUILD)
