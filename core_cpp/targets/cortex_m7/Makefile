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
  -fno-threadsafe-statics -DEIGEN_NO_MALLOC -I$(ROOT)/include -isystem $(EIGEN_INC) -I. \
  -I$(GOLDEN_DIR)
CFLAGS := $(ARCH) $(OPT) $(WARN) -std=c11
LDFLAGS := $(ARCH) --specs=nano.specs --specs=rdimon.specs -nostartfiles -T pil.ld \
  -Wl,--gc-sections

FLIGHT_SRC := lstm_fixed fixed_point flight_blob crc32 status
OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(FLIGHT_SRC))) $(BUILD)/pil_main.o $(BUILD)/startup.o
# The float flight core: the EKF and the sources it calls.
CORE_SRC := ekf elements mean_osc kepler atmosphere_exponential status
CORE_OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(CORE_SRC))) $(BUILD)/pil_core.o \
  $(BUILD)/startup.o

# Host build of the float-core runner, with Eigen's SIMD off: x86 Eigen vectorises reductions
# (SSE2, other summation order), which the scalar Cortex-M7 build does not (docs/pil.md).
HOST_CXX ?= g++
HOST_CXXFLAGS := -O2 -std=c++17 -ffp-contract=off -fno-exceptions -DEIGEN_DONT_VECTORIZE \
  -DEIGEN_NO_MALLOC -I$(ROOT)/include -isystem $(EIGEN_INC) -I. -I$(GOLDEN_DIR)

.PHONY: all core host-core clean
all: $(BUILD)/pil.elf
core: $(BUILD)/pil_core.elf
host-core: $(BUILD)/pil_core_host

$(BUILD):
	mkdir -p $@

$(BUILD)/%.o: $(ROOT)/src/%.cpp | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_main.o: pil_main.cpp pil_case.hpp pil_timing.hpp $(GOLDEN_DIR)/pil_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_core.o: pil_core.cpp pil_timing.hpp $(GOLDEN_DIR)/pil_core_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/startup.o: startup.c | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/pil.elf: $(OBJS) pil.ld
	$(CXX) $(LDFLAGS) -Wl,-Map=$(BUILD)/pil.map $(OBJS) -o $@
	$(SIZE) -A $@ > $(BUILD)/pil.size

$(BUILD)/pil_core.elf: $(CORE_OBJS) pil.ld
	$(CXX) $(LDFLAGS) -Wl,-Map=$(BUILD)/pil_core.map $(CORE_OBJS) -o $@ -lm
	$(SIZE) -A $@ > $(BUILD)/pil_core.size

CORE_SRC_FILES := $(addprefix $(ROOT)/src/,$(addsuffix .cpp,$(CORE_SRC)))
$(BUILD)/pil_core_host: pil_core.cpp pil_timing.hpp $(GOLDEN_DIR)/pil_core_golden.h \
  $(CORE_SRC_FILES) | $(BUILD)
	$(HOST_CXX) $(HOST_CXXFLAGS) pil_core.cpp $(CORE_SRC_FILES) -o $@

clean:
	rm -rf $(BUILD)
