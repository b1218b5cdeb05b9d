/*
 * protocol.h - wire format of the ADXL335 stream (docs/protocol.md is the
 * normative description; src/stewart/sensors/frames.py is the host side).
 *
 * Every frame is FRAME_LEN = 14 bytes, multi-byte fields little-endian:
 *
 *   0  0xA5        sync 0
 *   1  0x5A        sync 1
 *   2  type        0x01 sample, 0x02 status
 *   3  flags/code  sample: bits 0-2 log2(oversamples), bit 6 timer overrun,
 *                  bit 7 TX overflow, bits 3-5 zero; status: reason code
 *   4  seq lo      sample sequence number (uint16, wraps); a status frame
 *   5  seq hi      carries the number the next sample frame will have
 *   6..11          sample: X, Y, Z averaged counts x16 (uint16, 0..16368)
 *                  status: rate_hz, actual rate x100, (version << 8) | N
 *   12 crc lo      CRC-16/CCITT-FALSE over bytes 2..11
 *   13 crc hi
 */
#ifndef ADXL335_STREAM_PROTOCOL_H
#define ADXL335_STREAM_PROTOCOL_H

#define FRAME_LEN 14
#define FRAME_SYNC0 0xA5
#define FRAME_SYNC1 0x5A
#define FRAME_TYPE_SAMPLE 0x01
#define FRAME_TYPE_STATUS 0x02

#define PROTOCOL_VERSION 1

/* sample flags */
#define FLAG_LOG2N_MASK 0x07
#define FLAG_TIMER_OVERRUN 0x40
#define FLAG_TX_OVERFLOW 0x80

/* status reason codes */
#define STATUS_BOOT 0
#define STATUS_RATE_SET 1
#define STATUS_RATE_REJECTED 2
#define STATUS_BAD_COMMAND 3
#define STATUS_QUERY 4

/* host-settable sample rate bounds [Hz] */
#define RATE_MIN_HZ 1
#define RATE_MAX_HZ 500
#define RATE_DEFAULT_HZ 100

/* counts are sent as the oversample average times 2^COUNT_FRACTION_BITS */
#define COUNT_FRACTION_BITS 4
#define MAX_OVERSAMPLE 16

#endif
