// adxl335_stream.ino - lets the Arduino IDE open this folder as a sketch.
//
// The firmware is plain C against avr-libc in adxl335_stream.c (it defines
// main() itself and does not use the Arduino core: no setup()/loop(), no
// Serial, no millis()).  The IDE compiles every .c file of the sketch folder;
// because main() is defined here, the core's main() is never linked in.
//
// In the IDE: Tools > Board > "Arduino Mega or Mega 2560", Processor
// "ATmega2560", pick the port, then Upload.  From a shell instead:
//     make && make flash PORT=/dev/ttyACM0
// `make arduino` builds this folder with the IDE's own recipes (needs the
// Debian package arduino-core-avr); the tests run that ELF on simavr.
//
// Wiring (docs/protocol.md): ADXL335 X/Y/Z -> A0/A1/A2, VCC -> 3.3V,
// GND -> GND, and AREF -> 3.3V (the firmware uses the external AREF only).
