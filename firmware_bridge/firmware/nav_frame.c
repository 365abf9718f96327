#include "nav_frame.h"

size_t nav_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap)
{
    size_t o = 1;        /* the next byte to write; out[0] is the first block's code */
    size_t code_at = 0;  /* where the open block's code byte goes */
    uint8_t code = 1;    /* the open block's length + 1 */
    size_t i;

    if (out_cap == 0) {
        return 0;
    }
    for (i = 0; i < len; i++) {
        if (in[i] == 0) {
            /* A zero closes the block: its code says where the zero was. */
            if (o >= out_cap) {
                return 0;
            }
            out[code_at] = code;
            code_at = o++;
            code = 1;
            continue;
        }
        if (o >= out_cap) {
            return 0;
        }
        out[o++] = in[i];
        if (++code == 255) {
            /* A full block of 254 bytes, with no zero after it. */
            if (o >= out_cap) {
                return 0;
            }
            out[code_at] = 255;
            code_at = o++;
            code = 1;
        }
    }
    out[code_at] = code;
    return o;
}

enum nav_cobs_result nav_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap, size_t *out_len)
{
    size_t i = 0;
    size_t o = 0;

    while (i < len) {
        const uint8_t code = in[i];
        const size_t end = i + code;
        size_t k;

        if (code == 0) {
            return NAV_COBS_ZERO_INSIDE;
        }
        if (end > len) {
            return NAV_COBS_PAST_END;
        }
        for (k = i + 1; k < end; k++) {
            if (in[k] == 0) {
                return NAV_COBS_ZERO_INSIDE;
            }
            if (o >= out_cap) {
                return NAV_COBS_NO_ROOM;
            }
            out[o++] = in[k];
        }
        i = end;
        if (code != 255 && i < len) {
            if (o >= out_cap) {
                return NAV_COBS_NO_ROOM;
            }
            out[o++] = 0;
        }
    }
    *out_len = o;
    return NAV_COBS_OK;
}

uint16_t nav_crc16(const uint8_t *data, size_t len, uint16_t crc)
{
    size_t i;
    int bit;

    for (i = 0; i < len; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}
