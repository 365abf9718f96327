/* libFuzzer target: the controller's state machine under any script of host frames, line noise,
 * time steps (from microseconds to the 49-day uptime wrap) and protection trips.
 *
 * The fuzzer's bytes are read as the script; one step can be a steady stream, the way to ARMED.
 * After every step these must hold, or it aborts:
 * - outputs are zero unless the controller is ARMED;
 * - a DRIVE is acted on only in ARMED, and only when it is within the protocol's ranges;
 * - right after a tick, an ARMED controller's command has not expired, and lives at most the
 *   200 ms watchdog past the last valid DRIVE;
 * - everything it transmits is a whole, valid frame.
 */
#include <stdlib.h>
#include <string.h>

#include "../nav_controller.h"
#include "fuzz_target.h"

struct script {
    const uint8_t *data;
    size_t size;
    size_t at;
};

struct bench {
    struct nav_controller controller;
    struct nav_setpoint outputs;
    int64_t now_us;
    uint8_t host_seq;
    uint8_t strafes;
};

static uint32_t take(struct script *s, unsigned bytes)
{
    uint32_t value = 0;
    unsigned i;

    for (i = 0; i < bytes; i++) {
        value |= (uint32_t)(s->at < s->size ? s->data[s->at] : 0) << (8 * i);
        s->at++;
    }
    return value;
}

static void transmit(void *ctx, const uint8_t *bytes, size_t len)
{
    struct nav_packet packet;
    uint8_t version = 0;

    (void)ctx;
    if (len < 2 || len > NAV_MAX_WIRE || bytes[len - 1] != 0x00) {
        abort();
    }
    if (nav_parse_frame(bytes, len - 1, &packet, &version) != NAV_PARSE_OK) {
        abort();
    }
}

static void set_outputs(void *ctx, const struct nav_setpoint *setpoint)
{
    ((struct bench *)ctx)->outputs = *setpoint;
}

static void read_sensors(void *ctx, struct nav_measured *measured)
{
    const struct bench *b = ctx;

    measured->steer_cdeg = b->outputs.steer_cdeg;
    measured->speed_mm_s = b->outputs.speed_mm_s;
    measured->lateral_mm_s = b->outputs.lateral_mm_s;
}

static int32_t magnitude(int16_t v)
{
    return v < 0 ? -(int32_t)v : (int32_t)v;
}

static void trace(void *ctx, const struct nav_trace *t)
{
    const struct bench *b = ctx;
    const struct nav_drive *d = &t->drive;

    if (t->kind != NAV_TRACE_APPLY) {
        return;
    }
    if (b->controller.status.state != NAV_ARMED || d->ttl_ms == 0 || d->ttl_ms > NAV_MAX_TTL_MS ||
        magnitude(d->steer_cdeg) > NAV_MAX_STEER_CDEG || magnitude(d->speed_mm_s) > NAV_MAX_SPEED_MM_S ||
        magnitude(d->lateral_mm_s) > (b->strafes ? NAV_MAX_SPEED_MM_S : 0)) {
        abort();
    }
}

static void send(struct bench *b, const struct nav_packet *packet)
{
    uint8_t wire[NAV_MAX_WIRE];
    size_t n = nav_encode_frame(packet, NAV_PROTOCOL_VERSION, wire, sizeof wire);

    nav_controller_receive(&b->controller, wire, n, b->now_us);
}

static void host_frame(struct bench *b, struct script *s, uint8_t msg_id)
{
    struct nav_packet p;
    uint8_t flags = (uint8_t)take(s, 1);
    uint32_t uptime_ms = (uint32_t)(((b->now_us - b->controller.boot_us) / 1000) & 0xFFFFFFFF);

    memset(&p, 0, sizeof p);
    p.msg_id = msg_id;
    /* Mostly the next number, as a host sends; otherwise any, as a replay or a restart would. */
    p.seq = (flags & 1u) ? (uint8_t)take(s, 1) : b->host_seq++;
    if (msg_id == NAV_MSG_DRIVE) {
        p.u.drive.steer_cdeg = (int16_t)((int32_t)take(s, 2) - 32768);
        p.u.drive.speed_mm_s = (int16_t)((int32_t)take(s, 2) - 32768);
        p.u.drive.ttl_ms = (uint16_t)take(s, 1);
        p.u.drive.lateral_mm_s = (flags & 2u) ? (int16_t)((int32_t)take(s, 2) - 32768) : 0;
        /* Mostly stamped as a synced host would; otherwise any expiry, as a wrong clock gives. */
        p.u.drive.expires_ms = (flags & 4u) ? take(s, 4) : uptime_ms + p.u.drive.ttl_ms;
    } else if (msg_id == NAV_MSG_ESTOP) {
        p.u.estop_reason = (uint8_t)take(s, 1);
    }
    send(b, &p);
}

static void check(const struct bench *b, int ticked);

/* A host streaming one DRIVE at a steady period, ticking every millisecond between: the way to
 * ARMED, which random single steps would seldom find. */
static void stream(struct bench *b, struct script *s)
{
    struct nav_packet p;
    unsigned count = take(s, 1) % 64u;
    int64_t period_us = (int64_t)(take(s, 1) % 100u + 1u) * 1000;
    unsigned i;
    int64_t t;

    memset(&p, 0, sizeof p);
    p.msg_id = NAV_MSG_DRIVE;
    p.u.drive.steer_cdeg = (int16_t)((int32_t)take(s, 2) - 32768);
    p.u.drive.speed_mm_s = (int16_t)((int32_t)take(s, 2) - 32768);
    p.u.drive.ttl_ms = (uint16_t)take(s, 1);
    for (i = 0; i < count; i++) {
        p.seq = b->host_seq++;
        p.u.drive.expires_ms =
            (uint32_t)(((b->now_us - b->controller.boot_us) / 1000 + p.u.drive.ttl_ms) & 0xFFFFFFFF);
        send(b, &p);
        check(b, 0);
        for (t = 0; t < period_us; t += 1000) {
            b->now_us += 1000;
            nav_controller_tick(&b->controller, b->now_us);
            check(b, 1);
        }
    }
}

static void check(const struct bench *b, int ticked)
{
    const struct nav_controller *c = &b->controller;
    const struct nav_setpoint *o = &b->outputs;

    if (c->status.state != NAV_ARMED && (o->steer_cdeg != 0 || o->speed_mm_s != 0 || o->lateral_mm_s != 0)) {
        abort();
    }
    if (ticked && c->status.state == NAV_ARMED &&
        (b->now_us >= c->expires_us || c->expires_us - c->status.last_valid_us > NAV_WATCHDOG_US)) {
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static struct bench b;
    struct script s = {data, size, 0};
    struct nav_config config = {NAV_PROTOCOL_VERSION, 0};
    struct nav_hooks hooks = {&b, transmit, set_outputs, read_sensors, trace};
    uint8_t noise[64];
    unsigned steps;

    memset(&b, 0, sizeof b);
    config.strafes = b.strafes = (uint8_t)(take(&s, 1) & 1u);
    b.now_us = (int64_t)take(&s, 4);
    nav_controller_init(&b.controller, &config, &hooks, b.now_us);
    for (steps = 0; s.at < s.size && steps < 4096; steps++) {
        uint8_t op = (uint8_t)(take(&s, 1) % 9);
        int ticked = 0;
        size_t n, i;
        switch (op) {
        case 0: /* line noise, or a frame from a peer that made its own */
            n = take(&s, 1) % sizeof noise;
            for (i = 0; i < n; i++) {
                noise[i] = (uint8_t)take(&s, 1);
            }
            nav_controller_receive(&b.controller, noise, n, b.now_us);
            break;
        case 1:
            host_frame(&b, &s, NAV_MSG_DRIVE);
            break;
        case 2:
            stream(&b, &s);
            break;
        case 3:
            host_frame(&b, &s, NAV_MSG_ARM);
            break;
        case 4:
            host_frame(&b, &s, (take(&s, 1) & 1u) ? NAV_MSG_ESTOP : NAV_MSG_DISARM);
            break;
        case 5:
        case 6: /* time passes: up to 65 ms */
            b.now_us += (int64_t)take(&s, 2);
            nav_controller_tick(&b.controller, b.now_us);
            ticked = 1;
            break;
        case 7: /* a long silence: up to 49 days, the uptime's wrap */
            b.now_us += (int64_t)take(&s, 4) * 1000;
            nav_controller_tick(&b.controller, b.now_us);
            ticked = 1;
            break;
        default:
            nav_controller_trip(&b.controller, b.now_us);
            break;
        }
        check(&b, ticked);
    }
    return 0;
}
