# Host build of the firmware reference library and its tests (CI runs these through pytest:
# tests/device_bridge/test_bridge_firmware_cpp.py). The library itself is compiled with the
# Teensy's constraints: no exceptions, no RTTI, warnings as errors.
CXX      ?= g++
LIBFLAGS := -std=c++17 -O2 -Wall -Wextra -Werror -fno-exceptions -fno-rtti -Isrc
TESTFLAGS:= -std=c++17 -O2 -Wall -Wextra -Isrc
SOURCES  := $(wildcard src/refbike_fw/*.cpp)
BUILD    ?= build
VECTORS  ?= test/vectors.txt

.PHONY: test clean
$(BUILD)/%.o: src/refbike_fw/%.cpp src/refbike_fw/*.h
	@mkdir -p $(BUILD)
	$(CXX) $(LIBFLAGS) -c $< -o $@

$(BUILD)/test_firmware: test/test_firmware.cpp $(patsubst src/refbike_fw/%.cpp,$(BUILD)/%.o,$(SOURCES))
	$(CXX) $(TESTFLAGS) $^ -o $@

test: $(BUILD)/test_firmware
	$(BUILD)/test_firmware $(VECTORS)

clean:
	rm -rf $(BUILD)
