# Build the ADXL335 streaming firmware for the ATmega2560 (Arduino Mega 2560)
# with Debian's gcc-avr + avr-libc; no Arduino core is needed.
#
#   make            build/adxl335_stream.elf and build/adxl335_stream.hex
#   make flash PORT=/dev/ttyACM0    upload through the Mega's stk500v2 bootloader
#   make arduino    build the folder as the Arduino IDE does (see below)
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

.PHONY: all clean flash size arduino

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

# ---------------------------------------------------------------------------
# `make arduino`: this folder built as the Arduino IDE builds a sketch, to
# check that the .ino really opens, compiles and links there.  The steps and
# flags are the IDE's own recipes from the AVR core's platform.txt (1.8.x) for
# the board "Arduino Mega or Mega 2560" (boards.txt: atmega2560, 16 MHz,
# ARDUINO_AVR_MEGA2560): the whole core compiled into core.a with avr-gcc-ar,
# the .ino wrapped into a .ino.cpp behind #include <Arduino.h>, every .c of the
# folder compiled, all linked with -flto --gc-sections against core.a.  The
# core comes from Debian's arduino-core-avr.  One deviation: the core's
# WString.cpp does not compile with Debian's avr-gcc 5.4 (its float.h lacks
# DECIMAL_DIG; the IDE ships avr-gcc 7.3); the sketch never uses String, and an
# archive member is linked only when referenced, so the ELF is the same.
ARDUINO_AVR   ?= /usr/share/arduino/hardware/arduino/avr
ARDUINO_BUILD := $(BUILD)/arduino
CORE_DIR      := $(ARDUINO_AVR)/cores/arduino
CORE_C        := $(wildcard $(CORE_DIR)/*.c)
CORE_CPP      := $(filter-out %/WString.cpp,$(wildcard $(CORE_DIR)/*.cpp))
CORE_S        := $(wildcard $(CORE_DIR)/*.S)
IDE_DEFS      := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_MEGA2560 \
                 -DARDUINO_ARCH_AVR -I$(CORE_DIR) -I$(ARDUINO_AVR)/variants/mega -I.
IDE_CFLAGS    := -c -g -Os -w -std=gnu11 -ffunction-sections -fdata-sections -flto \
                 -fno-fat-lto-objects
IDE_CXXFLAGS  := -c -g -Os -w -std=gnu++11 -fpermissive -fno-exceptions -ffunction-sections \
                 -fdata-sections -fno-threadsafe-statics -Wno-error=narrowing -flto
IDE_SFLAGS    := -c -g -x assembler-with-cpp -flto
IDE_ELF       := $(ARDUINO_BUILD)/adxl335_stream.ino.elf

arduino: $(IDE_ELF)

$(IDE_ELF): adxl335_stream.ino $(SRCS) $(HDRS) Makefile
	@test -f $(CORE_DIR)/Arduino.h || { echo "error: no Arduino AVR core in $(ARDUINO_AVR); install the Debian package arduino-core-avr (sudo apt-get install arduino-core-avr) or set ARDUINO_AVR" >&2; exit 127; }
	rm -rf $(ARDUINO_BUILD) && mkdir -p $(ARDUINO_BUILD)/core
	set -e; for f in $(CORE_C); do $(CC) $(IDE_CFLAGS) $(IDE_DEFS) $$f -o $(ARDUINO_BUILD)/core/$$(basename $$f).o; done
	set -e; for f in $(CORE_CPP); do avr-g++ $(IDE_CXXFLAGS) $(IDE_DEFS) $$f -o $(ARDUINO_BUILD)/core/$$(basename $$f).o; done
	set -e; for f in $(CORE_S); do $(CC) $(IDE_SFLAGS) $(IDE_DEFS) $$f -o $(ARDUINO_BUILD)/core/$$(basename $$f).o; done
	avr-gcc-ar rcs $(ARDUINO_BUILD)/core.a $(ARDUINO_BUILD)/core/*.o
	{ echo '#include <Arduino.h>'; echo '#line 1 "adxl335_stream.ino"'; cat adxl335_stream.ino; } > $(ARDUINO_BUILD)/adxl335_stream.ino.cpp
	avr-g++ $(IDE_CXXFLAGS) $(IDE_DEFS) $(ARDUINO_BUILD)/adxl335_stream.ino.cpp -o $(ARDUINO_BUILD)/adxl335_stream.ino.cpp.o
	$(CC) $(IDE_CFLAGS) $(IDE_DEFS) adxl335_stream.c -o $(ARDUINO_BUILD)/adxl335_stream.c.o
	$(CC) -w -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections -mmcu=$(MCU) -o $@ \
	    $(ARDUINO_BUILD)/adxl335_stream.ino.cpp.o $(ARDUINO_BUILD)/adxl335_stream.c.o \
	    $(ARDUINO_BUILD)/core.a -lm
	$(SIZE) $@
