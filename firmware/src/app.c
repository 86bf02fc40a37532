/* See app.h. */
#include "app.h"

#include <stdbool.h>
#include <string.h>

#include "atomic_port.h"
#include "fct3065.h"
#include "frame.h"
#include "gyro.h"
#include "link.h"
#include "messages.h"
#include "mousepose_config.h"
#include "protocol.h"
#include "sampler.h"

/* S8.1 (1.4): the transmit ring keeps this much room free for answers: a SAMPLE or a periodic
 * HEALTH is queued only if it leaves it, so the answers of two unanswered commands (an ACK and
 * the INFO or HEALTH it announces, each, and the NAK of noise glued to its front, S2.8) always
 * fit and no answer is ever dropped. */
#define NAK_WIRE_LEN (MP_NAK_LEN + MP_HEADER_LEN + MP_CRC_LEN + 2u)
#define ACK_WIRE_LEN (MP_ACK_LEN + MP_HEADER_LEN + MP_CRC_LEN + 2u)
#define BIG_WIRE_LEN (MP_HEALTH_LEN(MP_N_SENSORS) > MP_INFO_LEN(MP_N_SENSORS)                    \
                          ? MP_HEALTH_LEN(MP_N_SENSORS) + MP_HEADER_LEN + MP_CRC_LEN + 2u           \
                          : MP_INFO_LEN(MP_N_SENSORS) + MP_HEADER_LEN + MP_CRC_LEN + 2u)
#define ANSWER_RESERVE ((uint16_t)(2u * (NAK_WIRE_LEN + ACK_WIRE_LEN + BIG_WIRE_LEN)))
_Static_assert(ANSWER_RESERVE + MP_SAMPLE_LEN(MP_N_SENSORS) + MP_GYRO * MP_SAMPLE_GYRO_LEN + 6u <
                   MP_TX_RING_SIZE,
               "the ring holds a SAMPLE next to the answer reserve");
/* t_us of tick k is k * 10^6 / tick_hz exactly (spec S6.1.2, 1.4). */
_Static_assert(1000000ul % MP_TICK_HZ == 0, "tick_hz must divide 10^6 (S6.2)");

/* S6.2.3 (1.4): what the host needs of this build's timing, in INFO. The latch window holds
 * every board and N of the build (measured in simavr: tests/test_firmware_simavr.py). */
#if MP_SCLK_TIMING == 1
#define INFO_LATCH_NS (MP_WIRING == 2 ? 26800u : 25800u)
#define INFO_SCLK_PERIOD_NS 1120u
#define INFO_BURST_US 50u
#else
#define INFO_LATCH_NS (MP_WIRING == 2 ? 38200u : 37200u)
#define INFO_SCLK_PERIOD_NS 2000u
#define INFO_BURST_US 140u
#endif
#define INFO_LATCH_JITTER_NS 1200u
#if MP_RESYNC_TIMING == 0
#define INFO_RESYNC_LOW_US 2u
#define INFO_RESYNC_IDLE_US 1700u
#else
#define INFO_RESYNC_LOW_US 10000u
#define INFO_RESYNC_IDLE_US 40000u
#endif

#define DEFERRED_MAX 4u /* commands queued behind a SET_CPI waiting for its write (S8.4) */

#define HEALTH_TICKS ((uint32_t)MP_HEALTH_PERIOD_MS * MP_TICK_HZ / 1000u)
_Static_assert(HEALTH_TICKS <= 65535u, "health_phase is 16 bits");

/* Global, not in the struct below: the UART's TX interrupt reaches it at a fixed address. */
mp_link_t app_tx_link;
/* First in RAM (the start of RAM is 256-aligned on both MCUs), so its alignment leaves no gap:
 * a .data section, which the link sorts by alignment (platformio.ini), at the price of its
 * zero image in flash. */
uint8_t app_tx_ring[MP_TX_RING_SIZE] __attribute__((aligned(256), section(".data.tx_ring")));

/* One SAMPLE, handed from the tick to the main loop: byte for byte its S6.1 payload, so the
 * main loop frames it as it is (no encoding pass). */
typedef struct __attribute__((packed)) {
    uint16_t seq;
    uint32_t t_us;
    uint8_t n;
    sampler_frame_sensor_t sensor[MP_N_SENSORS];
#if MP_GYRO
    mp_sample_gyro_t gyro; /* 1.4: S6.1.9 */
#endif
} snapshot_t;
_Static_assert(sizeof(snapshot_t) == MP_SAMPLE_LEN(MP_N_SENSORS) + MP_GYRO * MP_SAMPLE_GYRO_LEN,
               "S6.1 payload layout");
_Static_assert(MP_WIRING == MP_WIRING_SHARED_CLOCK || MP_WIRING == MP_WIRING_CLOCK_PER_SENSOR,
               "MP_WIRING is an S6.2 wiring value");

static struct {
    /* owned by the tick (interrupt) */
    sampler_t sampler;
#if MP_GYRO
    gyro_t gyro;
#endif
    uint16_t frame_phase;
    uint16_t seq;
    uint16_t health_phase;
    snapshot_t snap;
    /* shared: written by one side, read by the other */
    volatile bool snap_full;    /* tick -> main: snap holds a SAMPLE to frame */
    volatile bool booted;       /* tick -> main: the boot probe is done, send INFO */
    volatile bool streaming;    /* main -> tick: INFO sent, produce SAMPLEs */
    volatile bool health_due;   /* tick -> main */
    volatile uint16_t frame_div; /* main -> tick: ticks per SAMPLE */
    volatile uint32_t t_us;     /* of the newest tick */
    volatile bool cpi_pending;  /* main -> tick: a new cpi is queued, close the frame at its write */
    volatile bool cpi_done;     /* tick -> main: written, closing SAMPLE produced: ACK now */
    volatile uint16_t cpi_seq;  /* tick -> main (before cpi_done): the closing SAMPLE's seq;
                                 * volatile so its read stays after cpi_done's */
    mp_health_t health;         /* counters; the tick's are updated with interrupts on */
    /* tick -> main: the periodic HEALTH's clock and tick counters at the end of the tick it
     * is due in, however late the main loop queues it (spec S7.6: in the boot tick's phase) */
    uint32_t health_t_us, health_ticks, health_overruns;
    /* owned by the main loop */
    mp_cmd_rx_t rx;
    uint8_t reset_cause;
    uint16_t frame_hz;
    mp_command_t cpi_cmd;       /* the SET_CPI whose ACK waits for cpi_done */
    mp_command_t deferred[DEFERRED_MAX]; /* commands after it, answered in order (S8.1) */
    uint8_t n_deferred;
} app;

/* An external or watchdog reset without power-on or brown-out: the MCU rebooted, the sensors
 * (on their own 3.3 V supply) stayed powered, configured, and hold the motion since the last
 * read. reset_cause 0 (unknown: a bootloader cleared MCUSR) takes the power-on path. */
static bool warm_reset(uint8_t cause)
{
    return (cause & (MP_RESET_EXTERNAL | MP_RESET_WATCHDOG)) != 0 &&
           (cause & (MP_RESET_POWER_ON | MP_RESET_BROWN_OUT)) == 0;
}

void app_init(uint8_t reset_cause, void (*tx_kick)(void))
{
    bool warm = warm_reset(reset_cause);
    memset(&app, 0, sizeof app);
    app.reset_cause = reset_cause;
    app.frame_hz = MP_FRAME_HZ;
    app.frame_div = (uint16_t)(MP_TICK_HZ / MP_FRAME_HZ);
    mp_link_init(&app_tx_link, app_tx_ring, tx_kick);
    static const uint8_t delimiter = 0x00u; /* S2.4 */
    mp_link_put(&app_tx_link, &delimiter, 1);
    sampler_init(&app.sampler, MP_CPI, warm);
#if MP_GYRO
    gyro_init(&app.gyro);
#endif
}

static void send_info(uint8_t kind, uint8_t tag)
{
    mp_info_t info = {
        .info_kind = kind, .info_tag = tag,
        .latch_delay_ns = INFO_LATCH_NS, .latch_jitter_ns = INFO_LATCH_JITTER_NS,
        .latch_step_ns = 0, /* wiring 0 and 2: one edge latches every sensor */
        .sclk_period_ns = INFO_SCLK_PERIOD_NS, .hold_ns = (uint16_t)(FCT3065_T_HOLD_US * 1000),
        .burst_us = INFO_BURST_US,
        .resync_low_us = INFO_RESYNC_LOW_US, .resync_idle_us = INFO_RESYNC_IDLE_US,
        .resync_skip_ticks = MP_WIRING == 2 ? 0u : SAMPLER_RESYNC_SKIPPED_TICKS,
        .resync_first_ms = MP_RESYNC_FIRST_MS, .resync_max_ms = MP_RESYNC_MAX_MS,
        .fallback_resync_ms = MP_RESYNC_SILENT_MS,
        .fw_major = MP_FW_MAJOR, .fw_minor = MP_FW_MINOR, .fw_patch = MP_FW_PATCH,
        .n = MP_N_SENSORS, .tick_hz = MP_TICK_HZ, .frame_hz = app.frame_hz,
        .wiring = MP_WIRING, .reset_cause = app.reset_cause,
        .baud = MP_BAUD, .build_id = (uint32_t)MP_BUILD_ID, .board = MP_BOARD_ID,
    };
    /* Short critical sections only, here and below: each one delays the tick's entry, and
     * the tick's latch alignment (MP_LATCH_ALIGN_CYCLES) must cover the longest. */
    MP_ATOMIC(info.cpi = sampler_cpi(&app.sampler););
#if MP_GYRO
    info.gyro = 1;
    info.gyro_read_hz = MP_TICK_HZ; /* one reading per tick (S6.1.9) */
    MP_ATOMIC(const gyro_chip_t *c = app.gyro.chip; info.gyro_addr = c ? app.gyro.addr : 0;
              info.gyro_who_am_i = app.gyro.who_am_i;
              if (c) {
                  info.gyro_chip = c->info_chip;
                  info.gyro_range_dps = c->range_dps;
                  info.gyro_lsb_per_dps_x1000 = c->lsb_per_dps_x1000;
                  info.gyro_odr_hz = c->odr_hz;
                  info.gyro_lpf_hz = c->lpf_hz;
              });
#endif
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        MP_ATOMIC(info.product_id1[i] = app.sampler.sensor[i].product_id1;
                  info.product_id2[i] = app.sampler.sensor[i].product_id2;);
    }
    mp_link_send(&app_tx_link, MP_MSG_INFO, mp_encode_info(mp_link_payload(), &info));
}

static void send_health(bool answer)
{
    mp_health_t h;
    if (answer) { /* the newest tick counted when the command is answered */
        MP_ATOMIC(h.t_us = app.t_us; h.ticks = app.health.ticks;
                  h.tick_overruns = app.health.tick_overruns;);
    } else {
        MP_ATOMIC(h.t_us = app.health_t_us; h.ticks = app.health_ticks;
                  h.tick_overruns = app.health_overruns;);
    }
    MP_ATOMIC(h.frames_sent = app.health.frames_sent; /* together: S6.3.2 */
              h.frames_dropped = app.health.frames_dropped;);
    h.bad_commands = app.health.bad_commands; /* main loop only */
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        MP_ATOMIC(h.reinits[i] = app.sampler.sensor[i].reinits;
                  h.read_errors[i] = app.sampler.sensor[i].read_errors;);
    }
    h.tx_bytes_dropped = app_tx_link.bytes_dropped;
    h.n = MP_N_SENSORS;
    mp_link_send_keep(&app_tx_link, MP_MSG_HEALTH, mp_encode_health(mp_link_payload(), &h),
                      answer ? 0u : ANSWER_RESERVE);
}

/* Main loop: the tick's snapshot becomes a frame. */
static void send_sample(void)
{
    bool sent = mp_link_frame_keep(&app_tx_link, MP_MSG_SAMPLE, (const uint8_t *)&app.snap,
                                   (uint8_t)sizeof app.snap, ANSWER_RESERVE);
    MP_BARRIER(); /* done with snap before the tick may overwrite it */
    app.snap_full = false;
    MP_ATOMIC(
        if (sent) {
            app.health.frames_sent++;
        } else {
            app.health.frames_dropped++; /* seq moved on: the host sees the gap (S6.1.1) */
        });
}

/* Tick: a SAMPLE is produced; if the main loop has not framed the last one yet, this one is
 * dropped whole, and counted like a full transmit buffer (S7.5). */
static void produce_sample(uint32_t t_us)
{
    uint16_t seq = app.seq++;
    bool full = app.snap_full;
    /* One call (so it is inlined into the tick): the interval ends either way. */
    static sampler_frame_sensor_t discard[MP_N_SENSORS];
    sampler_take_frame(&app.sampler, full ? discard : app.snap.sensor);
#if MP_GYRO
    gyro_take_frame(&app.gyro, full ? NULL : &app.snap.gyro);
#endif
    if (full) {
        app.health.frames_dropped++;
        return;
    }
    app.snap.seq = seq;
    app.snap.t_us = t_us;
    app.snap.n = MP_N_SENSORS;
    MP_BARRIER(); /* snap complete before the main loop may read it */
    app.snap_full = true;
}

void app_tick(uint32_t t_us, uint8_t skipped)
{
    sampler_tick(&app.sampler); /* first: the latch comes before anything else */
#if MP_GYRO
    gyro_tick(&app.gyro); /* after the mice's reads: the TWI runs from its interrupt */
#endif
    app.t_us = t_us;
    if (skipped) { /* rare: no 32-bit add on every tick */
        app.health.tick_overruns += skipped;
    }
    app.health.ticks++;
    if (!app.streaming) {
        if (sampler_booted(&app.sampler)) {
            app.booted = true; /* the main loop sends INFO, then starts the stream */
        }
#if MP_GYRO
        gyro_take_frame(&app.gyro, NULL); /* the first SAMPLE's interval starts with the stream */
#endif
        return;
    }
    if (app.cpi_pending && sampler_cpi_written(&app.sampler)) {
        /* S8.4: this tick's read was the last at the old cpi: close the interval here and
         * start the frame phase afresh, so every SAMPLE after the ACK reads the new cpi. */
        app.cpi_pending = false;
        app.frame_phase = 0;
        produce_sample(t_us);
        app.cpi_seq = (uint16_t)(app.seq - 1u);
        MP_BARRIER(); /* cpi_seq set before the main loop may see cpi_done */
        app.cpi_done = true;
    } else if (++app.frame_phase >= app.frame_div) {
        app.frame_phase = 0;
        produce_sample(t_us);
    }
    if (++app.health_phase >= HEALTH_TICKS) {
        app.health_phase = 0;
        app.health_t_us = t_us;
        app.health_ticks = app.health.ticks;
        app.health_overruns = app.health.tick_overruns;
        app.health_due = true;
    }
}

bool app_pending(void)
{
    return app.streaming ? (app.snap_full || app.health_due || app.cpi_done) : app.booted;
}

static void handle(const mp_command_t *c);
static void answer(const mp_command_t *c, uint32_t value);

/* S6.2.1: the BOOT INFO after boot, before the first SAMPLE; S8.4.cpi (1.4, review 13's M1):
 * also before any command applied after tick B, so "ahead of the stream" is exactly "before
 * B's end" and a SET_CPI applied after B is ordered among the SAMPLEs like any. */
static void start_stream(void)
{
    send_info(MP_INFO_BOOT, 0);
    MP_ATOMIC(app.frame_phase = 0; app.streaming = true;);
}

#ifdef MP_HOST_TEST
__attribute__((weak)) void mp_test_interrupt_point(void) {}
#endif

void app_poll(void)
{
    if (!app.streaming) {
        if (app.booted) {
            start_stream();
        }
        return;
    }
    bool cpi_done = app.cpi_done; /* read first: set after the closing SAMPLE (S8.4) */
    MP_INTERRUPT_POINT(); /* a tick here may close the old cpi's interval: see `newer` */
    /* S7.6 (1.4): a periodic HEALTH goes after the SAMPLE of its due tick; a tick that sets
     * both while this pass frames the SAMPLE before sends its HEALTH in the next pass */
    bool health_due = app.health_due;
    bool full = app.snap_full; /* read once: a SAMPLE produced after these reads waits a pass */
    MP_BARRIER(); /* snap's seq is read after snap_full said it is complete */
    /* S8.4.cpi (a): no SAMPLE newer than the closing one before the ACK (a main loop a tick
     * late finds the next tick's SAMPLE waiting beside cpi_done): the ACK goes first then */
    bool newer = full && cpi_done && (uint16_t)(app.snap.seq - app.cpi_seq - 1u) < 0x8000u;
    if (full && !newer) {
        send_sample();
    }
    if (cpi_done) {
        app.cpi_done = false;
        answer(&app.cpi_cmd, sampler_cpi(&app.sampler));
        if (newer) { /* produced at the old rate: before a held SET_FRAME_RATE's ACK (S8.4) */
            send_sample();
        }
        /* the commands that came meanwhile, in order, until one waits again */
        uint8_t k = 0;
        while (k < app.n_deferred && !app.cpi_pending) {
            handle(&app.deferred[k++]);
        }
        memmove(app.deferred, app.deferred + k, (app.n_deferred - k) * sizeof app.deferred[0]);
        app.n_deferred = (uint8_t)(app.n_deferred - k);
    }
    if (health_due && app.health_due) { /* a deferred RESET_COUNTERS may have sent it */
        app.health_due = false;
        send_health(false);
    }
}

static void answer(const mp_command_t *c, uint32_t value)
{
    mp_link_send(&app_tx_link, MP_MSG_ACK, mp_encode_ack(mp_link_payload(), c->tag, c->type, value));
}

static void reject(const mp_command_t *c, uint8_t reason)
{
    MP_ATOMIC(app.health.bad_commands++;);
    mp_link_send(&app_tx_link, MP_MSG_NAK,
                 mp_encode_nak(mp_link_payload(), c->tag, c->type, reason));
}

static void reset_counters(void)
{
    /* S6.3.1: all of them, not seq or counts; in short critical sections (see send_info).
     * S7.6 (1.4): a periodic HEALTH due before the reset goes out before the ACK with the old
     * counters, every one, so every HEALTH after the ACK counts from the reset: the clock
     * counters are zeroed only in a critical section that finds no HEALTH due. */
    for (;;) {
        bool zeroed;
        MP_ATOMIC(zeroed = !app.health_due;
                  if (zeroed) { app.health.ticks = 0; app.health.tick_overruns = 0; });
        if (zeroed) {
            break;
        }
        app.health_due = false;
        send_health(false);
    }
    MP_ATOMIC(app.health.frames_sent = 0; app.health.frames_dropped = 0;);
    app.health.bad_commands = 0;
    app_tx_link.bytes_dropped = 0;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        MP_ATOMIC(sampler_reset_counters(&app.sampler, i););
    }
}

/* S8.4: the new rate from the next tick on. A SAMPLE the tick produced before the change
 * (while this loop was busy with the command's bytes) goes out now, before the ACK, so every
 * SAMPLE after the ACK is at the new rate. */
static void set_frame_rate(uint16_t frame_hz)
{
    bool old_rate_sample;
    app.frame_hz = frame_hz;
    MP_ATOMIC(app.frame_div = (uint16_t)(MP_TICK_HZ / frame_hz); app.frame_phase = 0;
              old_rate_sample = app.snap_full;);
    if (old_rate_sample) {
        send_sample();
    }
}

static void execute(const mp_command_t *c)
{
    switch (c->type) {
    case MP_CMD_GET_INFO:
        answer(c, 0);
        send_info(MP_INFO_ANSWER, c->tag); /* S6.2.1: right after its ACK */
        break;
    case MP_CMD_SET_FRAME_RATE:
        if (c->arg == 0 || c->arg > MP_TICK_HZ || MP_TICK_HZ % c->arg != 0) {
            reject(c, MP_NAK_OUT_OF_RANGE);
            break;
        }
        set_frame_rate((uint16_t)c->arg);
        answer(c, app.frame_hz);
        break;
    case MP_CMD_SET_CPI: {
        bool ok;
        MP_ATOMIC(ok = sampler_set_cpi(&app.sampler, (uint16_t)c->arg););
        if (!ok) {
            reject(c, MP_NAK_OUT_OF_RANGE);
            break;
        }
        if (!app.streaming) { /* no SAMPLE to order it among */
            answer(c, c->arg);
            break;
        }
        /* S8.4: the ACK waits for the write (within 6 + resync_skip_ticks ticks, S8.4.cpi)
         * and the SAMPLE that closes the old cpi's interval; app_poll sends it */
        app.cpi_cmd = *c;
        MP_ATOMIC(app.cpi_pending = true;);
        break;
    }
    case MP_CMD_RESET_COUNTERS:
        reset_counters();
        answer(c, 0);
        break;
    case MP_CMD_PING:
        answer(c, c->arg);
        break;
    default: /* MP_CMD_GET_HEALTH: mp_decode_command let nothing else through */
        answer(c, 0);
        send_health(true);
        break;
    }
}

static void handle(const mp_command_t *c)
{
    if (c->nak) {
        reject(c, c->nak);
    } else {
        execute(c);
    }
}

void app_rx_byte(uint8_t byte)
{
    mp_command_t c[2];
    uint8_t n = mp_cmd_rx_byte(&app.rx, byte, c);
    if (n && !app.streaming && app.booted) { /* tick B is over: its BOOT INFO comes first */
        start_stream();
    }
    for (uint8_t i = 0; i < n; i++) {
        if (app.cpi_pending || app.cpi_done) { /* behind a SET_CPI's ACK: in order (S8.1) */
            if (app.n_deferred < DEFERRED_MAX) {
                app.deferred[app.n_deferred++] = c[i];
            } else { /* more than the host may leave unanswered (S8.1): counted, dropped */
                MP_ATOMIC(app.health.bad_commands++;);
            }
            continue;
        }
        handle(&c[i]);
    }
}
