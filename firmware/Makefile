# MODUR module firmware (ATmega2560, avr-gcc + avr-libc), its simavr harness and a
# host build of its codec. Outputs go to $(BUILD) (git-ignored).
#
#   make                 image, harness and host codec
#   make size            flash and RAM use of the image
#   make CHANNEL_MAP=path/to/map.json BUILD=build/variant   an image for another map

CHANNEL_MAP ?= ../hw_bridge/channel_map.default.json
MODEL_PARAMS ?= ../hw_bridge/sim/model_params.json
BUILD ?= build
PYTHON ?= python3

MCU := atmega2560
F_CPU := 16000000UL
AVR_CC := avr-gcc
AVR_SIZE := avr-size
AVR_OBJCOPY := avr-objcopy
HOST_CC ?= cc

GEN := $(BUILD)/gen/channel_map.h
GEN_MODEL := $(BUILD)/gen/model_params.h
CODEC_SRC := codec/cobs.c codec/crc16.c codec/frame.c codec/wire.c
FW_SRC := src/main.c src/clock.c src/uart.c src/twi.c src/motors.c src/connectors.c \
          src/sensors.c src/ident.c src/tracker.c src/device.c $(CODEC_SRC)
SIM_SRC := sim/harness.c sim/args.c sim/knobs.c sim/twi_bus.c sim/module_model.c
HEADERS := $(wildcard codec/*.h src/*.h sim/*.h) $(GEN)
SIM_HEADERS := $(HEADERS) $(GEN_MODEL)

WARN := -Wall -Wextra -Wshadow -Wstrict-prototypes -Werror
AVR_CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 $(WARN) \
              -ffunction-sections -fdata-sections -Isrc -Icodec -I$(BUILD)/gen
AVR_LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections

SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr simavrparts 2>/dev/null || \
                   echo -I/usr/include/simavr -I/usr/include/simavr/parts)
SIMAVR_LIBS := -lsimavrparts -lsimavr -lelf -lpthread -lutil -lm
HOST_CFLAGS := -O2 -std=gnu11 -Wall -Wextra -Werror -Icodec -I$(BUILD)/gen

.PHONY: all size clean FORCE
all: $(BUILD)/modur-fw.elf $(BUILD)/modur-fw.hex $(BUILD)/modur-fw-sim $(BUILD)/libmodur_fw_codec.so

# Generated on every run (cheap) but rewritten only when its text changes: a
# different CHANNEL_MAP for the same BUILD directory is then never missed.
$(GEN): FORCE
	@$(PYTHON) tools/gen_channel_map.py $(CHANNEL_MAP) $@

# The simulated module's parameters: the same table the Python device reads.
$(GEN_MODEL): FORCE
	@$(PYTHON) tools/gen_model_params.py $(MODEL_PARAMS) $@

$(BUILD)/modur-fw.elf: $(FW_SRC) $(HEADERS)
	@mkdir -p $(@D)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) -o $@ $(FW_SRC)

$(BUILD)/modur-fw.hex: $(BUILD)/modur-fw.elf
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

# The harness simulates the chip; -Wno-unused-parameter for simavr's callback shapes.
$(BUILD)/modur-fw-sim: $(SIM_SRC) $(SIM_HEADERS)
	@mkdir -p $(@D)
	$(HOST_CC) -O2 -std=gnu11 -Wall -Wextra -Werror -Isim -Icodec -I$(BUILD)/gen \
	    $(SIMAVR_CFLAGS) -o $@ $(SIM_SRC) $(SIMAVR_LIBS)

$(BUILD)/libmodur_fw_codec.so: $(CODEC_SRC) $(HEADERS)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -shared -fPIC -o $@ $(CODEC_SRC)

size: $(BUILD)/modur-fw.elf
	$(AVR_SIZE) --format=avr --mcu=$(MCU) $<

clean:
	rm -rf $(BUILD)
