#include "nav_protocol.h"

#include <string.h>

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    put_u16(p, (uint16_t)(v & 0xFFFFu));
    put_u16(p + 2, (uint16_t)(v >> 16));
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)get_u16(p) | ((uint32_t)get_u16(p + 2) << 16);
}

/* Signed to unsigned converts modulo 2^n by the standard; the way back is spelled out, because C99
 * leaves converting an out-of-range value to a signed type to the implementation. */
static uint16_t from_i16(int16_t v)
{
    return (uint16_t)v;
}

static int16_t to_i16(uint16_t v)
{
    return v > 0x7FFFu ? (int16_t)((long)v - 65536L) : (int16_t)v;
}

static uint32_t from_i32(int32_t v)
{
    return (uint32_t)v;
}

static int32_t to_i32(uint32_t v)
{
    return v > 0x7FFFFFFFu ? -(int32_t)(0xFFFFFFFFu - v) - 1 : (int32_t)v;
}

struct layout {
    uint8_t payload_len;
    uint8_t schema;
};

static int layout_of(uint8_t msg_id, struct layout *out)
{
    switch (msg_id) {
    case NAV_MSG_DRIVE:
        out->payload_len = NAV_DRIVE_LEN;
        out->schema = NAV_SCHEMA_DRIVE;
        return 1;
    case NAV_MSG_ARM:
        out->payload_len = 0;
        out->schema = NAV_SCHEMA_ARM;
        return 1;
    case NAV_MSG_DISARM:
        out->payload_len = 0;
        out->schema = NAV_SCHEMA_DISARM;
        return 1;
    case NAV_MSG_ESTOP:
        out->payload_len = NAV_ESTOP_LEN;
        out->schema = NAV_SCHEMA_ESTOP;
        return 1;
    case NAV_MSG_TELEMETRY:
        out->payload_len = NAV_TELEMETRY_LEN;
        out->schema = NAV_SCHEMA_TELEMETRY;
        return 1;
    case NAV_MSG_EVENT:
        out->payload_len = NAV_EVENT_LEN;
        out->schema = NAV_SCHEMA_EVENT;
        return 1;
    default:
        return 0;
    }
}

static void pack_payload(const struct nav_packet *packet, uint8_t *p)
{
    const struct nav_drive *d = &packet->u.drive;
    const struct nav_telemetry *t = &packet->u.telemetry;
    const struct nav_event *e = &packet->u.event;

    switch (packet->msg_id) {
    case NAV_MSG_DRIVE:
        put_u16(p, from_i16(d->steer_cdeg));
        put_u16(p + 2, from_i16(d->speed_mm_s));
        put_u16(p + 4, d->ttl_ms);
        put_u32(p + 6, d->expires_ms);
        put_u16(p + 10, from_i16(d->lateral_mm_s));
        break;
    case NAV_MSG_ESTOP:
        p[0] = packet->u.estop_reason;
        break;
    case NAV_MSG_TELEMETRY:
        p[0] = t->state;
        p[1] = t->reason;
        p[2] = t->last_seq;
        put_u16(p + 3, t->last_seq_age_ms);
        put_u16(p + 5, t->crc_errors);
        put_u16(p + 7, t->seq_gaps);
        put_u16(p + 9, t->rejected);
        put_u16(p + 11, t->late_rejected);
        put_u16(p + 13, from_i16(t->steer_cdeg));
        put_u16(p + 15, from_i16(t->speed_mm_s));
        put_u32(p + 17, from_i32(t->enc_left));
        put_u32(p + 21, from_i32(t->enc_right));
        put_u32(p + 25, t->uptime_ms);
        put_u16(p + 29, from_i16(t->lateral_mm_s));
        break;
    case NAV_MSG_EVENT:
        p[0] = e->code;
        p[1] = e->state;
        put_u16(p + 2, e->detail);
        put_u32(p + 4, e->uptime_ms);
        break;
    default: /* ARM and DISARM carry nothing */
        break;
    }
}

static void unpack_payload(const uint8_t *p, struct nav_packet *packet)
{
    struct nav_drive *d = &packet->u.drive;
    struct nav_telemetry *t = &packet->u.telemetry;
    struct nav_event *e = &packet->u.event;

    switch (packet->msg_id) {
    case NAV_MSG_DRIVE:
        d->steer_cdeg = to_i16(get_u16(p));
        d->speed_mm_s = to_i16(get_u16(p + 2));
        d->ttl_ms = get_u16(p + 4);
        d->expires_ms = get_u32(p + 6);
        d->lateral_mm_s = to_i16(get_u16(p + 10));
        break;
    case NAV_MSG_ESTOP:
        packet->u.estop_reason = p[0];
        break;
    case NAV_MSG_TELEMETRY:
        t->state = p[0];
        t->reason = p[1];
        t->last_seq = p[2];
        t->last_seq_age_ms = get_u16(p + 3);
        t->crc_errors = get_u16(p + 5);
        t->seq_gaps = get_u16(p + 7);
        t->rejected = get_u16(p + 9);
        t->late_rejected = get_u16(p + 11);
        t->steer_cdeg = to_i16(get_u16(p + 13));
        t->speed_mm_s = to_i16(get_u16(p + 15));
        t->enc_left = to_i32(get_u32(p + 17));
        t->enc_right = to_i32(get_u32(p + 21));
        t->uptime_ms = get_u32(p + 25);
        t->lateral_mm_s = to_i16(get_u16(p + 29));
        break;
    case NAV_MSG_EVENT:
        e->code = p[0];
        e->state = p[1];
        e->detail = get_u16(p + 2);
        e->uptime_ms = get_u32(p + 4);
        break;
    default:
        break;
    }
}

static uint16_t frame_crc(const uint8_t *body, size_t covered, uint8_t schema)
{
    return nav_crc16(&schema, 1, nav_crc16(body, covered, 0xFFFFu));
}

size_t nav_encode_frame(const struct nav_packet *packet, uint8_t version, uint8_t *out, size_t out_cap)
{
    uint8_t body[NAV_MAX_BODY];
    struct layout layout;
    size_t covered;
    size_t written;

    if (!layout_of(packet->msg_id, &layout)) {
        return 0;
    }
    body[0] = (uint8_t)((version & 0x0Fu) << 4);
    body[1] = packet->msg_id;
    body[2] = packet->seq;
    pack_payload(packet, body + 3);
    covered = 3u + layout.payload_len;
    put_u16(body + covered, frame_crc(body, covered, layout.schema));
    written = out_cap == 0 ? 0 : nav_cobs_encode(body, covered + 2u, out, out_cap - 1u);
    if (written == 0) {
        return 0;
    }
    out[written] = 0x00;
    return written + 1u;
}

enum nav_parse_result nav_parse_frame(const uint8_t *frame, size_t len, struct nav_packet *packet, uint8_t *version)
{
    uint8_t body[NAV_MAX_ENCODED];
    size_t body_len = 0;
    struct layout layout;

    if (nav_cobs_decode(frame, len, body, sizeof body, &body_len) != NAV_COBS_OK) {
        /* Longer than any frame, so the decoder's own bound catches it first; counted as COBS alike. */
        return NAV_PARSE_COBS;
    }
    if (body_len < 5u) {
        return NAV_PARSE_SHORT;
    }
    if ((body[0] >> 4) != NAV_PROTOCOL_VERSION) {
        *version = (uint8_t)(body[0] >> 4);
        return NAV_PARSE_VERSION;
    }
    if ((body[0] & 0x0Fu) != 0) {
        return NAV_PARSE_FLAGS;
    }
    if (!layout_of(body[1], &layout)) {
        return NAV_PARSE_UNKNOWN_ID;
    }
    if (body_len != 5u + layout.payload_len) {
        return NAV_PARSE_LENGTH;
    }
    if (frame_crc(body, body_len - 2u, layout.schema) != get_u16(body + body_len - 2u)) {
        return NAV_PARSE_CRC;
    }
    memset(packet, 0, sizeof *packet);
    packet->msg_id = body[1];
    packet->seq = body[2];
    unpack_payload(body + 3, packet);
    return NAV_PARSE_OK;
}

uint32_t nav_decode_stats_non_crc(const struct nav_decode_stats *s)
{
    return s->cobs_errors + s->short_frames + s->bad_version + s->unknown_flags + s->unknown_ids + s->bad_lengths +
           s->oversize;
}

void nav_decoder_init(struct nav_decoder *decoder)
{
    memset(decoder, 0, sizeof *decoder);
}

void nav_decoder_reset(struct nav_decoder *decoder)
{
    decoder->len = 0;
    decoder->overflowed = 0;
}

static void count(struct nav_decode_stats *s, enum nav_parse_result result)
{
    switch (result) {
    case NAV_PARSE_OK:
        s->frames++;
        break;
    case NAV_PARSE_COBS:
        s->cobs_errors++;
        break;
    case NAV_PARSE_SHORT:
        s->short_frames++;
        break;
    case NAV_PARSE_VERSION:
        s->bad_version++;
        break;
    case NAV_PARSE_FLAGS:
        s->unknown_flags++;
        break;
    case NAV_PARSE_UNKNOWN_ID:
        s->unknown_ids++;
        break;
    case NAV_PARSE_LENGTH:
        s->bad_lengths++;
        break;
    case NAV_PARSE_CRC:
        s->crc_errors++;
        break;
    }
}

int nav_decoder_push(struct nav_decoder *decoder, uint8_t byte, struct nav_packet *packet)
{
    enum nav_parse_result result;
    uint8_t version = 0;

    if (byte != 0x00) {
        if (decoder->overflowed) {
            return 0;
        }
        if (decoder->len >= sizeof decoder->buf) {
            decoder->overflowed = 1;
            decoder->len = 0;
            return 0;
        }
        decoder->buf[decoder->len++] = byte;
        return 0;
    }
    if (decoder->overflowed) {
        decoder->stats.oversize++;
        decoder->overflowed = 0;
        return 0;
    }
    if (decoder->len == 0) {
        return 0; /* an empty frame: a spare delimiter */
    }
    result = nav_parse_frame(decoder->buf, decoder->len, packet, &version);
    decoder->len = 0;
    count(&decoder->stats, result);
    if (result == NAV_PARSE_VERSION) {
        decoder->stats.foreign_version = version;
    }
    return result == NAV_PARSE_OK;
}
