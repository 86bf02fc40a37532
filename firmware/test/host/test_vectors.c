/*
 * The firmware's framing, message encoders, TX ring and command receiver compiled for the
 * host, driven line by line from stdin by tests/test_firmware_vectors.py with the fields and
 * bytes of protocol/vectors/vectors.json. One answer line per request line:
 *
 *   crc HEX                        -> crc as 4 hex digits
 *   cobs HEX                       -> COBS encoding (no delimiter), hex
 *   sample seq t_us n {status x y quality}*          -> wire bytes (hex) from the TX ring
 *   info fw_major fw_minor fw_patch n tick_hz frame_hz cpi baud wiring reset_cause build_id
 *        {product_id1 product_id2}* board            -> wire bytes
 *   health t_us ticks tick_overruns frames_sent frames_dropped tx_bytes_dropped bad_commands n
 *        {reinits read_errors}*                      -> wire bytes
 *   ack tag cmd value | nak tag cmd reason           -> wire bytes
 *   rx HEX       -> the command receiver's verdict per completed frame, ';'-separated:
 *                   "ok TYPE TAG ARG" or "nak REASON TAG TYPE" (decimal), "-" if none
 *   fill N K     -> queue K SAMPLEs of n = N without draining: "QUEUED DROPPED_BYTES HEX"
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame.h"
#include "link.h"
#include "messages.h"

static mp_link_t link;
static uint8_t ring[MP_TX_RING_SIZE];
static void no_kick(void) {}

static char *tok(void) { return strtok(NULL, " \t\r\n"); }
static long long num(void)
{
    char *t = tok();
    if (!t) {
        fprintf(stderr, "missing number\n");
        exit(2);
    }
    return strtoll(t, NULL, 0);
}

static size_t unhex(const char *h, uint8_t *out, size_t cap)
{
    size_t n = strlen(h) / 2;
    if (n > cap) n = cap;
    for (size_t i = 0; i < n; i++) {
        unsigned v;
        sscanf(h + 2 * i, "%2x", &v);
        out[i] = (uint8_t)v;
    }
    return n;
}

static void print_hex(const uint8_t *b, size_t n)
{
    for (size_t i = 0; i < n; i++) printf("%02x", b[i]);
}

/* Everything queued so far, drained the way the UART interrupt does. */
static void drain_and_print(void)
{
    int16_t b;
    while ((b = mp_link_pop(&link)) >= 0) printf("%02x", (unsigned)b);
}

static void send(uint8_t type, uint8_t len)
{
    if (!mp_link_send(&link, type, len)) printf("DROPPED");
    drain_and_print();
}

static void do_sample(void)
{
    mp_sample_sensor_t s[8];
    uint16_t seq = (uint16_t)num();
    uint32_t t_us = (uint32_t)num();
    uint8_t n = (uint8_t)num();
    for (uint8_t i = 0; i < n; i++) {
        s[i].status = (uint8_t)num();
        s[i].x_counts = (int32_t)num();
        s[i].y_counts = (int32_t)num();
        s[i].quality = (uint8_t)num();
    }
    send(MP_MSG_SAMPLE, mp_encode_sample(mp_link_payload(), seq, t_us, n, s));
}

static void do_info(void)
{
    mp_info_t f;
    f.fw_major = (uint8_t)num();
    f.fw_minor = (uint8_t)num();
    f.fw_patch = (uint8_t)num();
    f.n = (uint8_t)num();
    f.tick_hz = (uint16_t)num();
    f.frame_hz = (uint16_t)num();
    f.cpi = (uint16_t)num();
    f.baud = (uint32_t)num();
    f.wiring = (uint8_t)num();
    f.reset_cause = (uint8_t)num();
    f.build_id = (uint32_t)num();
    for (uint8_t i = 0; i < f.n; i++) {
        f.product_id1[i] = (uint8_t)num();
        f.product_id2[i] = (uint8_t)num();
    }
    f.board = (uint8_t)num();
    f.gyro = (uint8_t)num(); /* 1.4 */
    f.gyro_chip = (uint8_t)num();
    f.gyro_addr = (uint8_t)num();
    f.gyro_who_am_i = (uint8_t)num();
    f.gyro_range_dps = (uint16_t)num();
    f.gyro_lsb_per_dps_x1000 = (uint32_t)num();
    f.gyro_read_hz = (uint16_t)num();
    f.gyro_odr_hz = (uint16_t)num();
    f.gyro_lpf_hz = (uint16_t)num();
    /* 1.4 (S6.2.3): the timing block */
    f.info_kind = (uint8_t)num();
    f.info_tag = (uint8_t)num();
    f.latch_delay_ns = (uint16_t)num();
    f.latch_jitter_ns = (uint16_t)num();
    f.latch_step_ns = (uint16_t)num();
    f.sclk_period_ns = (uint16_t)num();
    f.hold_ns = (uint16_t)num();
    f.burst_us = (uint16_t)num();
    f.resync_low_us = (uint16_t)num();
    f.resync_idle_us = (uint16_t)num();
    f.resync_skip_ticks = (uint16_t)num();
    f.resync_first_ms = (uint16_t)num();
    f.resync_max_ms = (uint16_t)num();
    f.fallback_resync_ms = (uint16_t)num();
    send(MP_MSG_INFO, mp_encode_info(mp_link_payload(), &f));
}

static void do_health(void)
{
    mp_health_t h;
    h.t_us = (uint32_t)num();
    h.ticks = (uint32_t)num();
    h.tick_overruns = (uint32_t)num();
    h.frames_sent = (uint32_t)num();
    h.frames_dropped = (uint32_t)num();
    h.tx_bytes_dropped = (uint32_t)num();
    h.bad_commands = (uint32_t)num();
    h.n = (uint8_t)num();
    for (uint8_t i = 0; i < h.n; i++) {
        h.reinits[i] = (uint16_t)num();
        h.read_errors[i] = (uint32_t)num();
    }
    send(MP_MSG_HEALTH, mp_encode_health(mp_link_payload(), &h));
}

static void do_rx(void)
{
    static uint8_t bytes[4096];
    mp_cmd_rx_t rx = {0}; /* each request is a stream of its own */
    char *h = tok();
    size_t n = h ? unhex(h, bytes, sizeof bytes) : 0;
    int any = 0;
    for (size_t i = 0; i < n; i++) {
        mp_command_t c[2];
        uint8_t k = mp_cmd_rx_byte(&rx, bytes[i], c);
        for (uint8_t j = 0; j < k; j++) {
            if (any++) putchar(';');
            if (c[j].nak) printf("nak %u %u %u", c[j].nak, c[j].tag, c[j].type);
            else printf("ok %u %u %" PRIu32, c[j].type, c[j].tag, c[j].arg);
        }
    }
    if (!any) putchar('-');
}

static void do_fill(void)
{
    uint8_t n = (uint8_t)num();
    long k = (long)num();
    mp_sample_sensor_t s[8];
    memset(s, 0x11, sizeof s);
    long queued = 0;
    link.bytes_dropped = 0;
    for (long i = 0; i < k; i++) {
        uint8_t len = mp_encode_sample(mp_link_payload(), (uint16_t)i, (uint32_t)i * 1000u, n, s);
        queued += mp_link_send(&link, MP_MSG_SAMPLE, len);
    }
    printf("%ld %" PRIu32 " ", queued, link.bytes_dropped);
    drain_and_print();
}

int main(void)
{
    static char line[16384];
    mp_link_init(&link, ring, no_kick);
    while (fgets(line, sizeof line, stdin)) {
        char *cmd = strtok(line, " \t\r\n");
        if (!cmd) continue;
        if (!strcmp(cmd, "crc")) {
            uint8_t b[256];
            char *h = tok();
            size_t n = h ? unhex(h, b, 255) : 0;
            printf("%04x", mp_crc16(b, (uint8_t)n));
        } else if (!strcmp(cmd, "cobs")) {
            uint8_t b[256], out[257];
            char *h = tok();
            size_t n = h ? unhex(h, b, 254) : 0;
            print_hex(out, mp_cobs_encode(b, (uint8_t)n, out));
        } else if (!strcmp(cmd, "sample")) {
            do_sample();
        } else if (!strcmp(cmd, "info")) {
            do_info();
        } else if (!strcmp(cmd, "health")) {
            do_health();
        } else if (!strcmp(cmd, "ack")) {
            uint8_t tag = (uint8_t)num(), c = (uint8_t)num();
            send(MP_MSG_ACK, mp_encode_ack(mp_link_payload(), tag, c, (uint32_t)num()));
        } else if (!strcmp(cmd, "nak")) {
            uint8_t tag = (uint8_t)num(), c = (uint8_t)num();
            send(MP_MSG_NAK, mp_encode_nak(mp_link_payload(), tag, c, (uint8_t)num()));
        } else if (!strcmp(cmd, "rx")) {
            do_rx();
        } else if (!strcmp(cmd, "fill")) {
            do_fill();
        } else {
            fprintf(stderr, "unknown request %s\n", cmd);
            return 2;
        }
        putchar('\n');
        fflush(stdout);
    }
    return 0;
}
