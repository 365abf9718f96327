/* libFuzzer target: any bytes through the streaming decoder.
 *
 * It must never hold more than one frame, must count every non-empty frame exactly once (as a
 * packet or under one discard reason), and every packet it yields must encode to a frame that
 * parses back to the same packet. A violation aborts, which the fuzzer reports as a crash.
 */
#include <stdlib.h>
#include <string.h>

#include "../nav_protocol.h"
#include "fuzz_target.h"

static uint32_t counted(const struct nav_decode_stats *s)
{
    return s->frames + s->crc_errors + nav_decode_stats_non_crc(s);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    struct nav_decoder decoder;
    struct nav_packet packet, again;
    uint8_t wire[NAV_MAX_WIRE];
    uint32_t frames_seen = 0;
    size_t run = 0, i, n;
    uint8_t version = 0;

    nav_decoder_init(&decoder);
    for (i = 0; i < size; i++) {
        int got = nav_decoder_push(&decoder, data[i], &packet);
        if (data[i] != 0x00) {
            run++;
        } else {
            frames_seen += run > 0;
            run = 0;
        }
        if (decoder.len > NAV_MAX_ENCODED || counted(&decoder.stats) != frames_seen) {
            abort();
        }
        if (got) {
            n = nav_encode_frame(&packet, NAV_PROTOCOL_VERSION, wire, sizeof wire);
            if (n < 2 || wire[n - 1] != 0x00) {
                abort();
            }
            if (nav_parse_frame(wire, n - 1, &again, &version) != NAV_PARSE_OK ||
                memcmp(&again, &packet, sizeof packet) != 0) {
                abort();
            }
        }
    }
    return 0;
}
