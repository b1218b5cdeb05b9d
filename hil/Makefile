# Build the simavr hardware-in-the-loop harness (Debian: simavr libsimavr-dev
# libelf-dev pkg-config gcc make).  `make` -> build/stewart_hil
CC      ?= gcc
BUILD   ?= build
PKGCONF ?= pkg-config
SIMAVR_CFLAGS := $(shell $(PKGCONF) --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS   := $(shell $(PKGCONF) --libs simavr 2>/dev/null || echo -lsimavr)
CFLAGS  ?= -O2
CFLAGS  += -std=gnu11 -Wall -Wextra -Werror $(SIMAVR_CFLAGS)
LDLIBS  := $(SIMAVR_LIBS) -lelf -lutil

.PHONY: all clean

all: $(BUILD)/stewart_hil

$(BUILD)/stewart_hil: stewart_hil.c Makefile
	@test -f /usr/include/simavr/sim_avr.h || $(PKGCONF) --exists simavr 2>/dev/null || { echo "error: simavr headers not found; install the Debian packages simavr libsimavr-dev libelf-dev pkg-config (sudo apt-get install simavr libsimavr-dev libelf-dev pkg-config)" >&2; exit 127; }
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ stewart_hil.c $(LDLIBS)

clean:
	rm -rf $(BUILD)
