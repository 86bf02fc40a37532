/* Per-tick schedule, accumulation and fault handling of the shared sensor bus; see sampler.h. */
#include "sampler.h"

#include <string.h>

#include "fct3065.h"
#include "protocol.h"

enum {
    SAMPLER_PHASE_IDLE = 0,
    SAMPLER_PHASE_PROBE_ID1, /* after the resync hold: read PRODUCT_ID1 of the faulted */
    SAMPLER_PHASE_PROBE_ID2,
};

/* Init write steps, done in bit order, one per tick (the tick gap is the write recovery). */
#define SAMPLER_W_UNLOCK 0x01u
#define SAMPLER_W_OPMODE 0x02u
#define SAMPLER_W_CONFIG 0x04u
#define SAMPLER_W_LOCK   0x08u
#define SAMPLER_W_INIT   0x0Fu
#define SAMPLER_W_CPI    (SAMPLER_W_UNLOCK | SAMPLER_W_CONFIG | SAMPLER_W_LOCK)

#define MS_TO_TICKS(ms) ((uint16_t)(((uint32_t)(ms) * MP_TICK_HZ + 999u) / 1000u))
#define US_TO_TICKS(us) ((uint16_t)(((uint32_t)(us) * MP_TICK_HZ + 999999ul) / 1000000ul))
/* +1: the idle must cover tSIWTT from the resync edge, which is inside a tick. */
#define SAMPLER_HOLD_TICKS      (US_TO_TICKS(FCT3065_T_SIWTT_US) + 1u)
#define SAMPLER_BOOT_HOLD_TICKS (US_TO_TICKS(FCT3065_T_SIWTT_SLEEP_US) + 1u)
#define SAMPLER_RETRY_FIRST     MS_TO_TICKS(MP_REINIT_FIRST_MS)
#define SAMPLER_RETRY_MAX       MS_TO_TICKS(MP_REINIT_MAX_MS)

/* A write is the last transfer of its tick; the next access is the next tick's first read. */
_Static_assert(1000000ul / MP_TICK_HZ > FCT3065_T_WRITE_RECOVERY_US + 200u,
               "tick too short for the write recovery after a maintenance write");

void sampler_init(sampler_t *s, uint16_t cpi)
{
    memset(s, 0, sizeof *s);
    int8_t code = fct3065_cpi_code(cpi);
    s->cpi_code = (uint8_t)(code < 0 ? 1 : code);
    s->fault_mask = MP_SENSOR_MASK;
    s->retry_backoff = SAMPLER_RETRY_FIRST;
    s->retry_in = SAMPLER_RETRY_FIRST;
    fct3065_init_bus();
    fct3065_resync_start();
    s->hold_ticks = SAMPLER_BOOT_HOLD_TICKS;
    s->phase = SAMPLER_PHASE_PROBE_ID1;
}

bool sampler_booted(const sampler_t *s) { return s->booted; }

static void sensor_fault(sampler_t *s, uint8_t i)
{
    uint8_t bit = (uint8_t)(1u << i);
    s->ok_mask &= (uint8_t)~bit;
    s->fault_mask |= bit;
    if (s->phase == SAMPLER_PHASE_IDLE && s->writes == 0) {
        s->retry_backoff = SAMPLER_RETRY_FIRST;
        s->retry_in = SAMPLER_RETRY_FIRST;
    }
}

/* MOTION_STATUS bits -> SAMPLE status bits: MOT 0x80 -> MOTION 0x02, DYOVF 0x10 -> DYOVF
 * 0x08, DXOVF 0x08 -> DXOVF 0x04. */
_Static_assert(FCT3065_MOTION_MOT >> 6 == MP_ST_MOTION && FCT3065_MOTION_DYOVF >> 1 == MP_ST_DYOVF &&
                   FCT3065_MOTION_DXOVF >> 1 == MP_ST_DXOVF, "status bit mapping");
#define MOTION_FLAGS(st) ((uint8_t)((((st) >> 1) & (MP_ST_DXOVF | MP_ST_DYOVF)) | \
                                    (((st) >> 6) & MP_ST_MOTION)))

/* Loops walk a mask down bit by bit: `1 << i` is a loop of its own on the AVR. */
static void accumulate(sampler_t *s, const uint8_t *st, const uint8_t *dx, const uint8_t *dy)
{
    uint8_t ok = s->ok_mask;
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++, p++, ok >>= 1) {
        if (!(ok & 1u)) {
            continue;
        }
        /* An unplugged line reads all ones through the pull-up; no chip reports MOT with
         * both overflows and a delta of -1 on both axes. */
        if ((st[i] & dx[i] & dy[i]) == 0xFFu) {
            sensor_fault(s, i);
            continue;
        }
        /* Never filter on the whole status byte: overflow still adds the saturated delta. */
        mp_sample_sensor_t *f = &p->frame; /* i32 sums wrap as the spec says (S6.1.3) */
        f->x_counts = (int32_t)((uint32_t)f->x_counts + (uint32_t)(int32_t)(int8_t)dx[i]);
        f->y_counts = (int32_t)((uint32_t)f->y_counts + (uint32_t)(int32_t)(int8_t)dy[i]);
        p->frame.status |= MOTION_FLAGS(st[i]);
    }
}

static void read_sensors(uint8_t reg, uint8_t out[MP_N_SENSORS])
{
    fct3065_read_t r;
    fct3065_read_all(reg, &r);
    fct3065_unpack(&r, out);
}

static void probe_id1(sampler_t *s)
{
    uint8_t v[MP_N_SENSORS];
    read_sensors(FCT3065_REG_PRODUCT_ID1, v);
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        if ((s->fault_mask & (1u << i)) && fct3065_product_id_ok(v[i])) {
            s->sensor[i].product_id1 = v[i];
            s->config_mask |= (uint8_t)(1u << i);
        }
    }
    s->phase = SAMPLER_PHASE_PROBE_ID2;
}

static void probe_id2(sampler_t *s)
{
    uint8_t v[MP_N_SENSORS];
    read_sensors(FCT3065_REG_PRODUCT_ID2, v);
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        if (s->config_mask & (1u << i)) {
            s->sensor[i].product_id2 = v[i];
        }
    }
    s->phase = SAMPLER_PHASE_IDLE;
    if (s->config_mask) {
        s->writes |= SAMPLER_W_INIT;
    } else {
        s->booted = true; /* nobody answered: boot is over all the same */
    }
}

/* Writes go to every chip: the values are the same for all, so working sensors just get
 * what they already have. */
static void write_step(sampler_t *s)
{
    uint8_t step = (uint8_t)(s->writes & (uint8_t)-s->writes); /* lowest pending */
    s->writes &= (uint8_t)~step;
    switch (step) {
    case SAMPLER_W_UNLOCK:
        fct3065_write_all(FCT3065_REG_WRITE_PROTECT, FCT3065_WRITE_PROTECT_UNLOCK);
        break;
    case SAMPLER_W_OPMODE:
        fct3065_write_all(FCT3065_REG_OPERATION_MODE, FCT3065_OPERATION_MODE_INIT);
        break;
    case SAMPLER_W_CONFIG:
        fct3065_write_all(FCT3065_REG_CONFIGURATION, s->cpi_code);
        break;
    default:
        fct3065_write_all(FCT3065_REG_WRITE_PROTECT, FCT3065_WRITE_PROTECT_LOCK);
        break;
    }
    if (s->writes == 0 && s->config_mask) {
        for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
            if ((s->config_mask & (1u << i)) && s->booted) {
                s->sensor[i].reinits++;
                s->sensor[i].frame.status |= MP_ST_REINIT;
            }
        }
        if (!s->booted) {
            s->notok_mask &= (uint8_t)~s->config_mask; /* the first interval starts now */
        }
        s->ok_mask |= s->config_mask;
        s->fault_mask &= (uint8_t)~s->config_mask;
        s->config_mask = 0;
        s->booted = true;
    }
}

static void check_id_or_quality(sampler_t *s)
{
    uint8_t v[MP_N_SENSORS];
    uint8_t quality = s->check_quality;
    s->check_quality = (uint8_t)!quality;
    read_sensors(quality ? FCT3065_REG_IMAGE_QUALITY : FCT3065_REG_PRODUCT_ID1, v);
    uint8_t ok = s->ok_mask;
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++, p++, ok >>= 1) {
        if (!(ok & 1u)) {
            continue;
        }
        if (quality) {
            p->frame.quality = v[i];
            p->frame.status |= MP_ST_QFRESH;
        } else if (!fct3065_product_id_ok(v[i])) {
            sensor_fault(s, i);
        }
    }
}

/* Exactly one transfer per tick, so the tick's bus time is flat. */
static void maintenance(sampler_t *s)
{
    if (s->phase == SAMPLER_PHASE_PROBE_ID1) {
        probe_id1(s);
    } else if (s->phase == SAMPLER_PHASE_PROBE_ID2) {
        probe_id2(s);
    } else if (s->writes) {
        write_step(s);
    } else {
        check_id_or_quality(s);
    }
}

/* Starts a re-init attempt (bus resync) when one is due. At the start of a tick, so a write
 * at the end of the previous tick had its recovery time. */
static bool retry_started(sampler_t *s)
{
    if (s->phase != SAMPLER_PHASE_IDLE || s->writes || s->config_mask || !s->fault_mask) {
        return false;
    }
    if (s->retry_in > 0) {
        s->retry_in--;
        return false;
    }
    fct3065_resync_start();
    s->resyncs++;
    s->hold_ticks = SAMPLER_HOLD_TICKS;
    s->phase = SAMPLER_PHASE_PROBE_ID1;
    s->retry_in = s->retry_backoff;
    s->retry_backoff = (uint16_t)(s->retry_backoff >= SAMPLER_RETRY_MAX / 2u
                                      ? SAMPLER_RETRY_MAX
                                      : s->retry_backoff * 2u);
    return true;
}

static void note_not_ok(sampler_t *s)
{
    uint8_t not_ok = (uint8_t)(MP_SENSOR_MASK & (uint8_t)~s->ok_mask);
    s->notok_mask |= not_ok;
    if (!s->booted) {
        return;
    }
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0; not_ok; i++, p++, not_ok >>= 1) {
        if (not_ok & 1u) {
            p->read_errors++;
            p->frame.status |= MP_ST_FAULT;
        }
    }
}

void sampler_tick(sampler_t *s)
{
    if (s->hold_ticks > 0) {
        s->hold_ticks--; /* bus idle: the chips keep their motion until the next read */
    } else if (retry_started(s)) {
        s->hold_ticks--; /* this tick is the first of the hold */
    } else {
        uint8_t st[MP_N_SENSORS], dx[MP_N_SENSORS], dy[MP_N_SENSORS];
        /* MOTION_STATUS latches the deltas: read both after every status read. */
        read_sensors(FCT3065_REG_MOTION_STATUS, st);
        read_sensors(FCT3065_REG_DELTA_X, dx);
        read_sensors(FCT3065_REG_DELTA_Y, dy);
        accumulate(s, st, dx, dy);
        maintenance(s);
    }
    note_not_ok(s);
}

void sampler_take_frame(sampler_t *s, sampler_frame_sensor_t out[MP_N_SENSORS])
{
    uint8_t notok = s->notok_mask;
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++, p++, out++, notok >>= 1) {
        *out = p->frame;
        if (!(out->status & MP_ST_FAULT) && !(notok & 1u)) {
            out->status |= MP_ST_OK;
        }
        p->frame.status = 0;
    }
    s->notok_mask = 0;
}

bool sampler_set_cpi(sampler_t *s, uint16_t cpi)
{
    int8_t code = fct3065_cpi_code(cpi);
    if (code < 0) {
        return false;
    }
    s->cpi_code = (uint8_t)code;
    s->writes |= SAMPLER_W_CPI;
    return true;
}

uint16_t sampler_cpi(const sampler_t *s) { return fct3065_cpi_table[s->cpi_code]; }

void sampler_reset_counters(sampler_t *s)
{
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        s->sensor[i].reinits = 0;
        s->sensor[i].read_errors = 0;
    }
}
