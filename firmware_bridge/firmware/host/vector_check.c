/* Runs every test vector of docs/protocol.md section 10 through the C library, reading the same
 * table the Python tests read: each frame must decode, through the streaming decoder, to exactly
 * the message, sequence number and fields its row gives, and those must encode back to the frame.
 *
 *   vector_check docs/protocol.md      exit 0 if every vector agrees, 1 if any does not
 *
 * A host program, so it uses stdio; the library it checks does not.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../nav_protocol.h"

#define MAX_LINE 2048
#define MAX_FIELDS 16

struct field {
    const char *name;
    long long value;
};

/* A field of a packet by its name in the spec; returns 0 for a name the message does not have. */
static int field_slot(struct nav_packet *p, const char *name, long long *get, const long long *set)
{
#define FIELD(msg, member, expr)                                                                                       \
    if (p->msg_id == (msg) && strcmp(name, #member) == 0) {                                                            \
        if (set != NULL) {                                                                                             \
            expr = (set[0]);                                                                                           \
        }                                                                                                              \
        *get = (long long)(expr);                                                                                      \
        return 1;                                                                                                      \
    }
    FIELD(NAV_MSG_DRIVE, steer_cdeg, p->u.drive.steer_cdeg)
    FIELD(NAV_MSG_DRIVE, speed_mm_s, p->u.drive.speed_mm_s)
    FIELD(NAV_MSG_DRIVE, ttl_ms, p->u.drive.ttl_ms)
    FIELD(NAV_MSG_DRIVE, expires_ms, p->u.drive.expires_ms)
    FIELD(NAV_MSG_DRIVE, lateral_mm_s, p->u.drive.lateral_mm_s)
    FIELD(NAV_MSG_ESTOP, reason, p->u.estop_reason)
    FIELD(NAV_MSG_TELEMETRY, state, p->u.telemetry.state)
    FIELD(NAV_MSG_TELEMETRY, reason, p->u.telemetry.reason)
    FIELD(NAV_MSG_TELEMETRY, last_seq, p->u.telemetry.last_seq)
    FIELD(NAV_MSG_TELEMETRY, last_seq_age_ms, p->u.telemetry.last_seq_age_ms)
    FIELD(NAV_MSG_TELEMETRY, crc_errors, p->u.telemetry.crc_errors)
    FIELD(NAV_MSG_TELEMETRY, seq_gaps, p->u.telemetry.seq_gaps)
    FIELD(NAV_MSG_TELEMETRY, rejected, p->u.telemetry.rejected)
    FIELD(NAV_MSG_TELEMETRY, late_rejected, p->u.telemetry.late_rejected)
    FIELD(NAV_MSG_TELEMETRY, steer_cdeg, p->u.telemetry.steer_cdeg)
    FIELD(NAV_MSG_TELEMETRY, speed_mm_s, p->u.telemetry.speed_mm_s)
    FIELD(NAV_MSG_TELEMETRY, enc_left, p->u.telemetry.enc_left)
    FIELD(NAV_MSG_TELEMETRY, enc_right, p->u.telemetry.enc_right)
    FIELD(NAV_MSG_TELEMETRY, uptime_ms, p->u.telemetry.uptime_ms)
    FIELD(NAV_MSG_TELEMETRY, lateral_mm_s, p->u.telemetry.lateral_mm_s)
    FIELD(NAV_MSG_EVENT, code, p->u.event.code)
    FIELD(NAV_MSG_EVENT, state, p->u.event.state)
    FIELD(NAV_MSG_EVENT, detail, p->u.event.detail)
    FIELD(NAV_MSG_EVENT, uptime_ms, p->u.event.uptime_ms)
#undef FIELD
    return 0;
}

/* How many fields each message has, so that a row cannot leave one out. */
static int field_count(uint8_t msg_id)
{
    switch (msg_id) {
    case NAV_MSG_DRIVE:
        return 5;
    case NAV_MSG_ESTOP:
        return 1;
    case NAV_MSG_TELEMETRY:
        return 14;
    case NAV_MSG_EVENT:
        return 4;
    default:
        return 0;
    }
}

static int msg_id_of(const char *name, uint8_t *id)
{
    static const struct {
        const char *name;
        uint8_t id;
    } names[] = {{"DRIVE", NAV_MSG_DRIVE},         {"ARM", NAV_MSG_ARM},     {"DISARM", NAV_MSG_DISARM},
                 {"ESTOP", NAV_MSG_ESTOP},         {"TELEMETRY", NAV_MSG_TELEMETRY}, {"EVENT", NAV_MSG_EVENT}};
    size_t i;

    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        if (strcmp(name, names[i].name) == 0) {
            *id = names[i].id;
            return 1;
        }
    }
    return 0;
}

/* Splits a table row into its cells, trimmed, with backticks removed; returns the cell count. */
static int cells_of(char *line, char **cells, int max_cells)
{
    int n = 0;
    char *p = strchr(line, '|');

    while (p != NULL && n < max_cells) {
        char *start = p + 1;
        char *end = strchr(start, '|');
        if (end == NULL) {
            break;
        }
        *end = '\0';
        while (*start == ' ' || *start == '`') {
            start++;
        }
        {
            char *tail = end - 1;
            while (tail >= start && (*tail == ' ' || *tail == '`')) {
                *tail-- = '\0';
            }
        }
        cells[n++] = start;
        p = end;
    }
    return n;
}

static int check_row(char *line, int row)
{
    char *cells[8];
    struct field fields[MAX_FIELDS];
    uint8_t wire[128];
    uint8_t encoded[NAV_MAX_WIRE];
    struct nav_packet expected, decoded;
    struct nav_decoder decoder;
    int n_fields = 0, n_cells, packets = 0, i;
    size_t wire_len = 0, encoded_len;
    char *token;

    n_cells = cells_of(line, cells, 8);
    if (n_cells != 4) {
        printf("FAIL row %d: %d cells, not 4\n", row, n_cells);
        return 0;
    }
    memset(&expected, 0, sizeof expected);
    if (!msg_id_of(cells[0], &expected.msg_id)) {
        printf("FAIL row %d: unknown message %s\n", row, cells[0]);
        return 0;
    }
    expected.seq = (uint8_t)strtol(cells[1], NULL, 10);
    for (token = strtok(cells[2], " "); token != NULL && strcmp(token, "-") != 0; token = strtok(NULL, " ")) {
        char *eq = strchr(token, '=');
        long long ignored;
        if (eq == NULL || n_fields == MAX_FIELDS) {
            printf("FAIL row %d: bad field %s\n", row, token);
            return 0;
        }
        *eq = '\0';
        fields[n_fields].name = token;
        fields[n_fields].value = strtoll(eq + 1, NULL, 10);
        if (!field_slot(&expected, token, &ignored, &fields[n_fields].value)) {
            printf("FAIL row %d: %s has no field %s\n", row, cells[0], token);
            return 0;
        }
        n_fields++;
    }
    if (n_fields != field_count(expected.msg_id)) {
        printf("FAIL row %d: %d fields for %s, which has %d\n", row, n_fields, cells[0], field_count(expected.msg_id));
        return 0;
    }
    for (token = strtok(cells[3], " "); token != NULL && wire_len < sizeof wire; token = strtok(NULL, " ")) {
        wire[wire_len++] = (uint8_t)strtoul(token, NULL, 16);
    }

    nav_decoder_init(&decoder);
    for (i = 0; i < (int)wire_len; i++) {
        if (nav_decoder_push(&decoder, wire[i], &decoded)) {
            packets++;
        }
    }
    if (packets != 1 || decoded.msg_id != expected.msg_id || decoded.seq != expected.seq) {
        printf("FAIL row %d: %s seq %u did not decode to itself (%d packets)\n", row, cells[0], expected.seq, packets);
        return 0;
    }
    for (i = 0; i < n_fields; i++) {
        long long got = 0;
        field_slot(&decoded, fields[i].name, &got, NULL);
        if (got != fields[i].value) {
            printf("FAIL row %d: %s.%s decoded %lld, the spec says %lld\n", row, cells[0], fields[i].name, got,
                   fields[i].value);
            return 0;
        }
    }
    encoded_len = nav_encode_frame(&expected, NAV_PROTOCOL_VERSION, encoded, sizeof encoded);
    if (encoded_len != wire_len || memcmp(encoded, wire, wire_len) != 0) {
        printf("FAIL row %d: %s seq %u encodes to other bytes\n", row, cells[0], expected.seq);
        return 0;
    }
    printf("ok %s seq %u\n", cells[0], expected.seq);
    return 1;
}

int main(int argc, char **argv)
{
    char line[MAX_LINE];
    FILE *doc;
    int in_table = 0, rows = 0, failures = 0;

    if (argc != 2) {
        fprintf(stderr, "usage: %s docs/protocol.md\n", argv[0]);
        return 2;
    }
    doc = fopen(argv[1], "r");
    if (doc == NULL) {
        fprintf(stderr, "vector_check: cannot read %s\n", argv[1]);
        return 2;
    }
    while (fgets(line, sizeof line, doc) != NULL) {
        if (strstr(line, "<!-- vectors:begin -->") != NULL) {
            in_table = 1;
        } else if (strstr(line, "<!-- vectors:end -->") != NULL) {
            in_table = 0;
        } else if (in_table && line[0] == '|' && strstr(line, "---") == NULL && strstr(line, "| message |") == NULL) {
            rows++;
            failures += !check_row(line, rows);
        }
    }
    fclose(doc);
    printf("%d vectors, %d failed\n", rows, failures);
    return rows > 0 && failures == 0 ? 0 : 1;
}
