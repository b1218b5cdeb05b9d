# Build the ADXL335 streaming firmware for the ATmega2560 (Arduino Mega 2560)
# with Debian's gcc-avr + avr-libc; no Arduino core is needed.
#
#   make            build/adxl335_stream.elf and build/adxl335_stream.hex
#   make flash PORT=/dev/ttyACM0    upload through the Mega's stk500v2 bootloader
#   make clean
MCU     ?= atmega2560
F_CPU   ?= 16000000UL
PORT    ?= /dev/ttyACM0
CC      := avr-gcc
OBJCOPY := avr-objcopy
SIZE    := avr-size
AVRDUDE ?= avrdude
BUILD   ?= build
TARGET  := $(BUILD)/adxl335_stream

CFLAGS  := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror \
           -ffunction-sections -fdata-sections
LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections

SRCS := adxl335_stream.c
HDRS := protocol.h

.PHONY: all clean flash size

all: $(TARGET).elf $(TARGET).hex

$(BUILD):
	mkdir -p $(BUILD)

$(TARGET).elf: $(SRCS) $(HDRS) Makefile | $(BUILD)
	@command -v $(CC) >/dev/null || { echo "error: $(CC) not found; install the Debian packages gcc-avr avr-libc binutils-avr (sudo apt-get install gcc-avr avr-libc binutils-avr)" >&2; exit 127; }
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ $(SRCS)

$(TARGET).hex: $(TARGET).elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(TARGET).elf
	$(SIZE) $<

flash: $(TARGET).hex
	$(AVRDUDE) -p m2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$(TARGET).hex:i

clean:
	rm -rf $(BUILD)
