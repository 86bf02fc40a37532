/* See app.h. */
#include "app.h"

#include <stdbool.h>
#include <string.h>

#include "link.h"
#include "messages.h"
#include "mousepose_config.h"
#include "protocol.h"
#include "sampler.h"

#define HEALTH_TICKS ((uint32_t)MP_HEALTH_PERIOD_MS * MP_TICK_HZ / 1000u)

/* Global, not in the struct below: the UART's TX interrupt reaches it at a fixed address. */
mp_link_t app_tx_link;

static struct {
    sampler_t sampler;
    mp_cmd_rx_t rx;
    uint8_t reset_cause;
    bool streaming;       /* INFO sent, SAMPLEs flowing */
    uint16_t frame_hz;
    uint16_t frame_div;   /* ticks per SAMPLE */
    uint16_t frame_phase;
    uint16_t seq;
    uint32_t health_phase;
    uint32_t t_us;        /* of the newest tick */
    mp_health_t health;   /* counters only; per-sensor ones live in the sampler */
} app;

void app_init(uint8_t reset_cause, void (*tx_kick)(void))
{
    memset(&app, 0, sizeof app);
    app.reset_cause = reset_cause;
    app.frame_hz = MP_FRAME_HZ;
    app.frame_div = (uint16_t)(MP_TICK_HZ / MP_FRAME_HZ);
    mp_link_init(&app_tx_link, tx_kick);
    static const uint8_t delimiter = 0x00u; /* S2.4 */
    mp_link_put(&app_tx_link, &delimiter, 1);
    sampler_init(&app.sampler, MP_CPI);
}


static void send_info(void)
{
    mp_info_t info = {
        .fw_major = MP_FW_MAJOR, .fw_minor = MP_FW_MINOR, .fw_patch = MP_FW_PATCH,
        .n = MP_N_SENSORS, .tick_hz = MP_TICK_HZ, .frame_hz = app.frame_hz,
        .cpi = sampler_cpi(&app.sampler), .baud = MP_BAUD,
        .wiring = MP_WIRING_SHARED_CLOCK, .reset_cause = app.reset_cause,
        .build_id = (uint32_t)MP_BUILD_ID,
    };
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        info.product_id1[i] = app.sampler.sensor[i].product_id1;
        info.product_id2[i] = app.sampler.sensor[i].product_id2;
    }
    mp_link_send(&app_tx_link, MP_MSG_INFO, mp_encode_info(mp_link_payload(), &info));
}

static void send_health(void)
{
    mp_health_t *h = &app.health;
    h->t_us = app.t_us;
    h->tx_bytes_dropped = app_tx_link.bytes_dropped;
    h->n = MP_N_SENSORS;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        h->reinits[i] = app.sampler.sensor[i].reinits;
        h->read_errors[i] = app.sampler.sensor[i].read_errors;
    }
    mp_link_send(&app_tx_link, MP_MSG_HEALTH, mp_encode_health(mp_link_payload(), h));
}

static void send_sample(void)
{
    sampler_frame_sensor_t f[MP_N_SENSORS];
    mp_sample_sensor_t out[MP_N_SENSORS];
    sampler_take_frame(&app.sampler, f);
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        out[i].status = f[i].status;
        out[i].x_counts = f[i].x_counts;
        out[i].y_counts = f[i].y_counts;
        out[i].quality = f[i].quality;
    }
    uint8_t len = mp_encode_sample(mp_link_payload(), app.seq++, app.t_us, MP_N_SENSORS, out);
    if (mp_link_send(&app_tx_link, MP_MSG_SAMPLE, len)) {
        app.health.frames_sent++;
    } else {
        app.health.frames_dropped++; /* seq moved on: the host sees the gap (S6.1.1) */
    }
}

void app_tick(uint32_t t_us, uint8_t late)
{
    app.t_us = t_us;
    app.health.tick_overruns += late;
    app.health.ticks++;
    sampler_tick(&app.sampler);
    if (!app.streaming) {
        if (!sampler_booted(&app.sampler)) {
            return;
        }
        send_info(); /* S6.2.1: after boot, before the first SAMPLE */
        app.streaming = true;
        app.frame_phase = 0;
    }
    if (++app.frame_phase >= app.frame_div) {
        app.frame_phase = 0;
        send_sample();
    }
    if (++app.health_phase >= HEALTH_TICKS) {
        app.health_phase = 0;
        send_health();
    }
}

static void answer(const mp_command_t *c, uint32_t value)
{
    mp_link_send(&app_tx_link, MP_MSG_ACK, mp_encode_ack(mp_link_payload(), c->tag, c->type, value));
}

static void reject(const mp_command_t *c, uint8_t reason)
{
    app.health.bad_commands++;
    mp_link_send(&app_tx_link, MP_MSG_NAK,
                 mp_encode_nak(mp_link_payload(), c->tag, c->type, reason));
}

static void reset_counters(void)
{
    memset(&app.health, 0, sizeof app.health); /* S6.3.1: all of them, not seq or counts */
    app_tx_link.bytes_dropped = 0;
    sampler_reset_counters(&app.sampler);
}

static void execute(const mp_command_t *c)
{
    switch (c->type) {
    case MP_CMD_GET_INFO:
        answer(c, 0);
        send_info();
        break;
    case MP_CMD_SET_FRAME_RATE:
        if (c->arg == 0 || c->arg > MP_TICK_HZ || MP_TICK_HZ % c->arg != 0) {
            reject(c, MP_NAK_OUT_OF_RANGE);
            break;
        }
        app.frame_hz = (uint16_t)c->arg;
        app.frame_div = (uint16_t)(MP_TICK_HZ / c->arg);
        app.frame_phase = 0;
        answer(c, app.frame_hz);
        break;
    case MP_CMD_SET_CPI:
        if (!sampler_set_cpi(&app.sampler, (uint16_t)c->arg)) {
            reject(c, MP_NAK_OUT_OF_RANGE);
            break;
        }
        answer(c, c->arg);
        break;
    case MP_CMD_RESET_COUNTERS:
        reset_counters();
        answer(c, 0);
        break;
    case MP_CMD_PING:
        answer(c, c->arg);
        break;
    default: /* MP_CMD_GET_HEALTH: mp_decode_command let nothing else through */
        answer(c, 0);
        send_health();
        break;
    }
}

void app_rx_byte(uint8_t byte)
{
    mp_command_t c[2];
    uint8_t n = mp_cmd_rx_byte(&app.rx, byte, c);
    for (uint8_t i = 0; i < n; i++) {
        if (c[i].nak) {
            reject(&c[i], c[i].nak);
        } else {
            execute(&c[i]);
        }
    }
}
