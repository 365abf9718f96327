/* The message layouts, the frame encoder and the streaming decoder of docs/protocol.md
 * (sections 2 to 6), for the controller side.
 *
 * Portable C99: no heap, nothing from libc beyond <stdint.h>, <stddef.h> and <string.h>. The
 * decoder takes one byte at a time, as a UART receive interrupt delivers them.
 */
#ifndef NAV_PROTOCOL_H
#define NAV_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "nav_frame.h"

#define NAV_PROTOCOL_VERSION 3u

enum nav_msg_id {
    NAV_MSG_DRIVE = 0x01,
    NAV_MSG_ARM = 0x02,
    NAV_MSG_DISARM = 0x03,
    NAV_MSG_ESTOP = 0x04,
    NAV_MSG_TELEMETRY = 0x81,
    NAV_MSG_EVENT = 0x82
};

/* Payload bytes per message, and the schema byte its CRC covers (section 4). */
#define NAV_DRIVE_LEN 12u
#define NAV_ESTOP_LEN 1u
#define NAV_TELEMETRY_LEN 31u
#define NAV_EVENT_LEN 8u
#define NAV_SCHEMA_DRIVE 0x9Eu
#define NAV_SCHEMA_ARM 0x3Fu
#define NAV_SCHEMA_DISARM 0x75u
#define NAV_SCHEMA_ESTOP 0x63u
#define NAV_SCHEMA_TELEMETRY 0xBCu
#define NAV_SCHEMA_EVENT 0xA2u

/* Header (3) + the longest payload + CRC (2); COBS adds one byte, the delimiter one more. */
#define NAV_MAX_BODY (3u + NAV_TELEMETRY_LEN + 2u)
#define NAV_MAX_ENCODED (NAV_MAX_BODY + 1u)
#define NAV_MAX_WIRE (NAV_MAX_ENCODED + 1u)

/* Limits of the DRIVE fields (section 6). */
#define NAV_MAX_TTL_MS 200
#define NAV_MAX_STEER_CDEG 18000
#define NAV_MAX_SPEED_MM_S 10000
#define NAV_NO_AGE 0xFFFFu

struct nav_drive {
    int16_t steer_cdeg;
    int16_t speed_mm_s;
    uint16_t ttl_ms;
    uint32_t expires_ms;
    int16_t lateral_mm_s;
};

struct nav_telemetry {
    uint8_t state;
    uint8_t reason;
    uint8_t last_seq;
    uint16_t last_seq_age_ms;
    uint16_t crc_errors;
    uint16_t seq_gaps;
    uint16_t rejected;
    uint16_t late_rejected;
    int16_t steer_cdeg;
    int16_t speed_mm_s;
    int32_t enc_left;
    int32_t enc_right;
    uint32_t uptime_ms;
    int16_t lateral_mm_s;
};

struct nav_event {
    uint8_t code;
    uint8_t state;
    uint16_t detail;
    uint32_t uptime_ms;
};

/* One decoded frame: msg_id says which member of the union holds its fields. */
struct nav_packet {
    uint8_t msg_id;
    uint8_t seq;
    union {
        struct nav_drive drive;
        uint8_t estop_reason;
        struct nav_telemetry telemetry;
        struct nav_event event;
    } u;
};

/* Why a frame was discarded, in the order section 3 checks; one reason per frame. */
enum nav_parse_result {
    NAV_PARSE_OK = 0,
    NAV_PARSE_COBS,
    NAV_PARSE_SHORT,
    NAV_PARSE_VERSION,
    NAV_PARSE_FLAGS,
    NAV_PARSE_UNKNOWN_ID,
    NAV_PARSE_LENGTH,
    NAV_PARSE_CRC
};

/* The decoder's counters; each discarded frame counts once, under its reason. */
struct nav_decode_stats {
    uint32_t frames;
    uint32_t cobs_errors;
    uint32_t short_frames;
    uint32_t bad_version;
    uint32_t unknown_flags;
    uint32_t unknown_ids;
    uint32_t bad_lengths;
    uint32_t crc_errors;
    uint32_t oversize;
    uint32_t foreign_version; /* the version of the last frame discarded for its version, 0 if none */
};

struct nav_decoder {
    uint8_t buf[NAV_MAX_ENCODED];
    uint8_t len;
    uint8_t overflowed; /* past NAV_MAX_ENCODED: everything up to the next 0x00 is dropped */
    struct nav_decode_stats stats;
};

/* Every frame discarded for anything but its CRC, as TELEMETRY's `rejected` counts them. */
uint32_t nav_decode_stats_non_crc(const struct nav_decode_stats *stats);

/* Encodes a packet with the given protocol version (NAV_PROTOCOL_VERSION but to emulate a foreign
 * peer) into out, delimiter included; returns the bytes written, or 0 if out_cap is too small or
 * msg_id is unknown. NAV_MAX_WIRE always suffices. */
size_t nav_encode_frame(const struct nav_packet *packet, uint8_t version, uint8_t *out, size_t out_cap);

/* Parses one frame (delimiter excluded). On NAV_PARSE_VERSION, *version is the frame's version. */
enum nav_parse_result nav_parse_frame(const uint8_t *frame, size_t len, struct nav_packet *packet, uint8_t *version);

void nav_decoder_init(struct nav_decoder *decoder);

/* Forgets a partial frame (after a reconnect); the counters stay. */
void nav_decoder_reset(struct nav_decoder *decoder);

/* Takes one received byte; returns 1 when it completed a valid frame, now in *packet. */
int nav_decoder_push(struct nav_decoder *decoder, uint8_t byte, struct nav_packet *packet);

#endif
