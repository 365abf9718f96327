/* COBS framing and the CRC of docs/protocol.md (sections 2 and 4), for the controller side.
 *
 * Portable C99: no heap, nothing from libc beyond <stdint.h> and <stddef.h>. Every function
 * works on buffers the caller owns, and never writes past the capacity it is given.
 */
#ifndef NAV_FRAME_H
#define NAV_FRAME_H

#include <stddef.h>
#include <stdint.h>

/* What nav_cobs_decode found wrong; the Python decoder raises on the same frames. */
enum nav_cobs_result {
    NAV_COBS_OK = 0,
    NAV_COBS_ZERO_INSIDE = -1, /* a 0x00 inside the frame: 0x00 only delimits */
    NAV_COBS_PAST_END = -2,    /* a code byte that points past the end of the frame */
    NAV_COBS_NO_ROOM = -3      /* the output buffer is too small */
};

/* The longest encoding of len bytes: one code byte per 254 bytes, and one more. */
#define NAV_COBS_MAX_ENCODED(len) ((len) + (len) / 254u + 1u)

/* Encodes len bytes of in into out (no delimiter); returns the bytes written, 0 if out_cap is too small. */
size_t nav_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap);

/* Decodes one frame (its delimiter excluded) into out; *out_len is the decoded length on success. */
enum nav_cobs_result nav_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap, size_t *out_len);

/* CRC-16/CCITT-FALSE: poly 0x1021, no reflection, no final xor. Start with crc = 0xFFFF; pass
 * a previous result to continue over several pieces. Its check value over "123456789" is 0x29B1. */
uint16_t nav_crc16(const uint8_t *data, size_t len, uint16_t crc);

#endif
