/*
 * Sampler: owns the per-tick schedule on the shared bus, the cumulative counts and the health
 * of every sensor. Each tick costs the same bus time: MOTION_STATUS, DELTA_X, DELTA_Y of all
 * sensors, then exactly one maintenance transfer (PRODUCT_ID1 check and IMAGE_QUALITY on
 * alternate ticks, or one step of a (re)initialisation). Faulted sensors are retried with a
 * doubling, capped schedule; a retry resyncs the bus and idles it for tSIWTT, during which
 * working sensors keep their motion in the chip.
 */
#ifndef MP_SAMPLER_H
#define MP_SAMPLER_H

#include <stdbool.h>
#include <stdint.h>

#include "messages.h"
#include "mousepose_config.h"

/* What one SAMPLE carries per sensor (spec S6.1). */
typedef mp_sample_sensor_t sampler_frame_sensor_t;

typedef struct {
    /* What the next SAMPLE carries (spec S6.1): status = bits gathered over the current frame
     * interval (OK is decided when the frame is taken), x/y_counts = cumulative since boot,
     * wrapping (S6.1.3), quality = last IMAGE_QUALITY, 0 before the first. */
    mp_sample_sensor_t frame;
    uint8_t product_id1;  /* last valid PRODUCT_ID1, 0 if the sensor never answered */
    uint8_t product_id2;
    uint16_t reinits;     /* returns to OK after a fault (boot init not counted) */
    uint32_t read_errors; /* ticks in which this sensor could not be read */
} sampler_sensor_t;

typedef struct {
    sampler_sensor_t sensor[MP_N_SENSORS];
    uint8_t ok_mask;      /* configured, answering */
    uint8_t fault_mask;   /* not answering / not yet initialised; being retried */
    uint8_t notok_mask;   /* not OK at some tick of the current frame interval */
    uint8_t config_mask;  /* answered a probe; waiting for its init writes */
    uint8_t writes;       /* pending init write steps (SAMPLER_W_* bits) */
    uint8_t phase;        /* SAMPLER_PHASE_* */
    uint8_t cpi_code;     /* index into fct3065_cpi_table */
    uint8_t check_quality;/* maintenance alternation */
    bool booted;          /* the boot probe and init have run (success or not) */
    uint16_t hold_ticks;  /* bus must stay idle (tSIWTT after a resync) */
    uint16_t retry_in;    /* ticks until the next re-init attempt */
    uint16_t retry_backoff;
    uint32_t resyncs;
} sampler_t;

/* Starts with every sensor unknown: the first tick resyncs the bus and the boot probe runs
 * after the power-up wait, as ticks, so boot can never hang on a missing sensor. */
void sampler_init(sampler_t *s, uint16_t cpi);
void sampler_tick(sampler_t *s);
bool sampler_booted(const sampler_t *s);
/* Takes the interval's per-sensor state for one SAMPLE and starts a new interval. */
void sampler_take_frame(sampler_t *s, sampler_frame_sensor_t out[MP_N_SENSORS]);
/* Queue a resolution change (takes effect within 3 ticks); false if cpi is not supported. */
bool sampler_set_cpi(sampler_t *s, uint16_t cpi);
uint16_t sampler_cpi(const sampler_t *s);
void sampler_reset_counters(sampler_t *s);

#endif /* MP_SAMPLER_H */
