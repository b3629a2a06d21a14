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
DEPS := -MMD -MP  # header dependencies (.d next to each object), so header edits rebuild
WARN := -Wall -Wextra
# EIGEN_DONT_VECTORIZE as on the host (CMakeLists.txt, PUBLIC on cubecorr_core): the M7 has no
# SIMD Eigen would use, and the same definition everywhere keeps one layout of the Eigen types.
CXXFLAGS := $(ARCH) $(OPT) $(WARN) -std=c++17 -fno-exceptions -fno-rtti \
  -fno-threadsafe-statics -DEIGEN_NO_MALLOC -DEIGEN_DONT_VECTORIZE -I$(ROOT)/include \
  -isystem $(EIGEN_INC) -I. -I$(GOLDEN_DIR) $(DEPS)
CFLAGS := $(ARCH) $(OPT) $(WARN) -std=c11
LDFLAGS := $(ARCH) --specs=nano.specs --specs=rdimon.specs -nostartfiles -T pil.ld \
  -Wl,--gc-sections

FLIGHT_SRC := lstm_fixed fixed_point flight_blob crc32 status
OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(FLIGHT_SRC))) $(BUILD)/pil_main.o $(BUILD)/startup.o
# The float flight core: the EKF and the sources it calls.
CORE_SRC := ekf elements mean_osc kepler atmosphere_exponential status
CORE_OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(CORE_SRC))) $(BUILD)/pil_core.o \
  $(BUILD)/startup.o

# The planner and the full tick with the LSTM corrector: every flight source but the HIL node's
# packet code and the float network engine, which the tick never calls (left out to save their
# compile time; --gc-sections would drop them anyway).
FSW_UNUSED := fsw_node space_packet crc16 sequence_check mode_manager rnn_float
FSW_SRC := $(filter-out $(FSW_UNUSED),$(notdir $(basename $(wildcard $(ROOT)/src/*.cpp))))
FSW_OBJS := $(addprefix $(BUILD)/,$(addsuffix .o,$(FSW_SRC))) $(BUILD)/pil_fsw.o \
  $(BUILD)/startup.o

# The same objects linked once more with every non-exact libm call traced (libm_trace.c).
LIBM_WRAPPED := sin cos atan asin acos exp log atan2 hypot pow
TRACE_LDFLAGS := $(foreach f,$(LIBM_WRAPPED),-Wl,--wrap=$(f))

.PHONY: all core fsw clean
all: $(BUILD)/pil.elf
core: $(BUILD)/pil_core.elf
fsw: $(BUILD)/pil_fsw.elf $(BUILD)/pil_fsw_trace.elf

$(BUILD):
	mkdir -p $@

$(BUILD)/%.o: $(ROOT)/src/%.cpp Makefile | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_main.o: pil_main.cpp Makefile pil_case.hpp pil_timing.hpp $(GOLDEN_DIR)/pil_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_core.o: pil_core.cpp Makefile pil_timing.hpp $(GOLDEN_DIR)/pil_core_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/pil_fsw.o: pil_fsw.cpp Makefile pil_timing.hpp $(GOLDEN_DIR)/pil_fsw_golden.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/startup.o: startup.c | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/libm_trace.o: libm_trace.c Makefile | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/pil.elf: $(OBJS) pil.ld
	$(CXX) $(LDFLAGS) -Wl,-Map=$(BUILD)/pil.map $(OBJS) -o $@
	$(SIZE) -A $@ > $(BUILD)/pil.size

$(BUILD)/pil_core.elf: $(CORE_OBJS) pil.ld
	$(CXX) $(LDFLAGS) -Wl,-Map=$(BUILD)/pil_core.map $(CORE_OBJS) -o $@ -lm
	$(SIZE) -A $@ > $(BUILD)/pil_core.size

# The tick image's stack region: 16 KiB. Its measured high-water mark is 11.2 KB (plan solve,
# NnCorrector + FlightSoftware init, start and every tick; docs/pil.md "Footprint"), and the
# 32 KiB default would take the flight configuration past the stm32f7's 512 KB of SRAM.
FSW_STACK := -Wl,--defsym=PIL_STACK_SIZE=0x4000

$(BUILD)/pil_fsw.elf: $(FSW_OBJS) pil.ld
	$(CXX) $(LDFLAGS) $(FSW_STACK) -Wl,-Map=$(BUILD)/pil_fsw.map $(FSW_OBJS) -o $@ -lm
	$(SIZE) -A $@ > $(BUILD)/pil_fsw.size

$(BUILD)/pil_fsw_trace.elf: $(FSW_OBJS) $(BUILD)/libm_trace.o pil.ld
	$(CXX) $(LDFLAGS) $(FSW_STACK) $(TRACE_LDFLAGS) $(FSW_OBJS) $(BUILD)/libm_trace.o -o $@ -lm

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*.d)
