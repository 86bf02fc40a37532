/* The gyro layer: probe, configure, read every tick, sum; see gyro.h. */
#include "gyro.h"

#include <stddef.h>
#include <string.h>

#include "protocol.h"
#include "twi_port.h"

enum { GYRO_PHASE_PROBE = 0, GYRO_PHASE_INIT, GYRO_PHASE_RUN };
enum { T_NONE = 0, T_PROBE, T_WRITE, T_READ };

/* The chips probed, in this order, each at its addresses (one probe a tick). */
static const gyro_chip_t *const gyro_chips[] = {&gyro_chip_mpu6050, &gyro_chip_lsm6dso,
                                                &gyro_chip_lsm6ds3};
#define GYRO_N_CHIPS (sizeof gyro_chips / sizeof gyro_chips[0])
#define GYRO_N_PROBES (2u * GYRO_N_CHIPS)

#define MS_TO_TICKS(ms) ((uint16_t)(((uint32_t)(ms) * MP_TICK_HZ + 999u) / 1000u))
/* Readings that do not change at all for this long: the chip stopped updating (a real one's
 * noise moves at least one axis by several LSB every reading). */
#define GYRO_STUCK_TICKS MS_TO_TICKS(MP_GYRO_STUCK_MS)
_Static_assert(MS_TO_TICKS(MP_GYRO_STUCK_MS) >= 10u, "stuck detection too quick");

void gyro_init(gyro_t *g)
{
    memset(g, 0, sizeof *g);
    twi_init();
}

/* Nothing valid from the chip this tick (NACK, bus error, unfinished): back to the probe. */
static void fault(gyro_t *g)
{
    g->chip = NULL;
    g->phase = GYRO_PHASE_PROBE;
    g->probe = 0;
    g->st |= MP_GYRO_ST_FAULT;
}

static void probe_result(gyro_t *g, twi_result_t res)
{
    const gyro_chip_t *c = gyro_chips[g->probe >> 1];
    if (res == TWI_DONE) {
        g->who_am_i = g->r[0];
        if (g->r[0] == c->who_am_i) {
            g->chip = c;
            g->addr = c->addr[g->probe & 1u];
            g->phase = GYRO_PHASE_INIT;
            g->step = 0;
            g->absent = false;
            return;
        }
    }
    if (++g->probe == GYRO_N_PROBES) {
        g->probe = 0;
        g->absent = true;
    }
}

/* A reading (6 bytes of the chip's rate registers) into the sums. */
static bool reading(gyro_t *g)
{
    bool same = memcmp(g->r, g->last, sizeof g->r) == 0;
    memcpy(g->last, g->r, sizeof g->r);
    if (g->wait) { /* the chip's start-up after its init: not yet a rate */
        g->wait--;
        g->same = 0;
        return false;
    }
    g->same = same ? (uint16_t)(g->same + 1u) : 0u;
    if (g->same >= GYRO_STUCK_TICKS) {
        g->st |= MP_GYRO_ST_STUCK;
        fault(g); /* re-initialised: a chip that reset to sleep comes back */
        g->same = 0;
        return false;
    }
    uint8_t hi = g->chip->big_endian ? 0u : 1u;
    for (uint8_t a = 0; a < 3u; a++) {
        int16_t v = (int16_t)((uint16_t)g->r[2u * a + hi] << 8 | g->r[2u * a + (1u - hi)]);
        g->sum[a] = (int32_t)((uint32_t)g->sum[a] + (uint32_t)(int32_t)v);
        if (a == 2u && (v == INT16_MAX || v == INT16_MIN)) {
            g->st |= MP_GYRO_ST_SATURATED;
        }
    }
    return true;
}

/* The previous tick's transaction: true if it brought a valid reading. */
static bool collect(gyro_t *g, twi_result_t res)
{
    switch (g->pending) {
    case T_PROBE:
        probe_result(g, res);
        return false;
    case T_WRITE:
        if (res != TWI_DONE) {
            fault(g);
        } else if (++g->step == g->chip->n_init) {
            g->phase = GYRO_PHASE_RUN;
            g->wait = MS_TO_TICKS(g->chip->startup_ms);
        }
        return false;
    case T_READ:
        if (res != TWI_DONE) {
            fault(g);
            return false;
        }
        return reading(g);
    default:
        return false;
    }
}

static void start_next(gyro_t *g)
{
    switch (g->phase) {
    case GYRO_PHASE_PROBE: {
        const gyro_chip_t *c = gyro_chips[g->probe >> 1];
        g->w[0] = c->who_am_i_reg;
        g->pending = T_PROBE;
        twi_start(c->addr[g->probe & 1u], g->w, 1, g->r, 1);
        break;
    }
    case GYRO_PHASE_INIT:
        g->w[0] = g->chip->init[g->step].reg;
        g->w[1] = g->chip->init[g->step].value;
        g->pending = T_WRITE;
        twi_start(g->addr, g->w, 2, NULL, 0);
        break;
    default:
        g->w[0] = g->chip->rate_reg;
        g->pending = T_READ;
        twi_start(g->addr, g->w, 1, g->r, sizeof g->r);
        break;
    }
}

void gyro_tick(gyro_t *g)
{
    twi_result_t res = twi_take();
    if (res == TWI_BUSY) { /* a whole tick was not enough: a line held low, a hung slave */
        twi_abort();
        res = TWI_ERROR;
    }
    bool got = collect(g, res);
    if (got) {
        if (g->notok_run && g->found_once) {
            g->st |= MP_GYRO_ST_REINIT;
            g->reinits++;
        }
        g->found_once = true;
        g->notok_run = false;
    } else {
        g->notok = true;
        g->notok_run = true;
        if (g->found_once) {
            g->read_errors++;
        }
    }
    if (g->phase == GYRO_PHASE_PROBE && g->absent) {
        g->st |= MP_GYRO_ST_MISSING;
    }
    start_next(g);
}

void gyro_take_frame(gyro_t *g, mp_sample_gyro_t *out)
{
    if (out) {
        uint8_t st = g->st;
        if (g->notok) {
            st |= MP_GYRO_ST_FAULT;
        } else {
            st = (uint8_t)((st | MP_GYRO_ST_OK) & ~MP_GYRO_ST_FAULT);
        }
        out->status = st;
        out->x_sum = g->sum[0];
        out->y_sum = g->sum[1];
        out->z_sum = g->sum[2];
    }
    g->st = 0;
    g->notok = false;
}
