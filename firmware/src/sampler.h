/*
 * Sampler: owns the per-tick schedule on the shared bus, the cumulative counts and the health
 * of every sensor. Each tick costs the same bus time, back to back: MOTION_STATUS, DELTA_X,
 * DELTA_Y of all sensors, then exactly one maintenance transfer (PRODUCT_ID1 check and
 * IMAGE_QUALITY on alternate ticks, or one step of a (re)initialisation); only then the
 * unpacking and accumulation, so the burst does not grow with N.
 *
 * A fault costs the healthy sensors nothing: a faulted sensor is probed in the maintenance
 * slot like the others (its PRODUCT_ID1 is read anyway); a line that reads all ones (unplugged,
 * held by the pull-up) is simply left alone; a chip that answers its ID is re-initialised in
 * the next maintenance slots while the others are read as usual. Only a chip that answers
 * garbage (neither all ones nor a valid ID: out of step, stuck low) gets a serial-port resync,
 * and, as a slow fallback (MP_RESYNC_SILENT_MS), a line that stays all ones,
 * right after a tick's last transfer. On the shared SCLK the bus then skips the ticks that
 * cover tSIWTT (one at 1 kHz), flagged SKIPPED in the next SAMPLE (spec S6.1, S6.1.8); with one
 * SCLK per sensor (MP_WIRING 2) only the resynced lines sit out those ticks, and no tick of the
 * others is skipped, the long resync's 50 ms included.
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
    /* What the next SAMPLE carries (spec S6.1): x/y_counts = cumulative since boot, wrapping
     * (S6.1.3), quality = last IMAGE_QUALITY, 0 before the first. The status bits are
     * gathered as bit-planes in sampler_t (one bit per sensor) and put together only when
     * the frame is taken; frame.status is unused. */
    mp_sample_sensor_t frame;
    uint8_t quality_good; /* last quality a later PRODUCT_ID1 check confirmed: held in FAULT */
    uint8_t product_id1;  /* last valid PRODUCT_ID1, 0 if the sensor never answered */
    uint8_t product_id2;
    uint16_t reinits;     /* returns to OK after a fault (boot init not counted) */
    uint32_t read_errors; /* ticks in which this sensor was not OK (not read, S6.3) */
} sampler_sensor_t;

typedef struct {
    sampler_sensor_t sensor[MP_N_SENSORS];
    uint8_t ok_mask;      /* configured, answering */
    uint8_t fault_mask;   /* not answering / not yet initialised; probed every other tick */
    uint8_t notok_mask;   /* not OK at some tick of the current frame interval */
    /* Status bit-planes of the current frame interval (bit i: sensor i), straight from the
     * raw port samples of the reads: no per-sensor work in a tick. */
    uint8_t st_motion, st_dxovf, st_dyovf, st_fault, st_reinit, st_qfresh;
    uint8_t config_mask;  /* answered a probe; waiting for PRODUCT_ID2 and its init writes */
    uint8_t writes;       /* pending init write steps (SAMPLER_W_* bits) */
    uint8_t phase;        /* SAMPLER_PHASE_* */
    uint8_t cpi_code;     /* index into fct3065_cpi_table */
    uint8_t next_cpi_code;/* a SET_CPI waiting for the lock of the set before it (S8.4.cpi) */
    bool cpi_next;
    /* A SET_CPI after boot waits for its CONFIGURATION write: a resync that a probe finds
     * due meanwhile waits for that write, a return for the set's lock (spec S8.4.cpi, 1.4:
     * at most 6 + resync_skip_ticks ticks from the command, whatever the sensors do). */
    bool cpi_wait;
    uint8_t resync_later; /* a resync found due while cpi_wait (garbage 1, fallback 2) */
    uint8_t later_mask;   /* returns found while a set of writes ran: after its lock */
    uint8_t check_quality;/* maintenance alternation */
    uint8_t since_id1;    /* maintenance slots since the last PRODUCT_ID1 read (S6.1.8) */
    bool booted;          /* the boot probe and init have run (success or not) */
    bool warm;            /* MCU-only reset: the chips stayed powered and hold motion */
    bool resync_due;      /* a faulted chip answered garbage: resync after this tick */
    uint8_t resync_lines; /* the faulted lines probed when it became due (one SCLK each) */
    bool skipped;         /* a tick of the current frame interval read no sensor */
    /* Lines held out of the transfers (SCLK low, then tSIWTT) after a resync: every line on
     * the shared SCLK (the tick then reads no sensor), only the resynced ones with one SCLK
     * per sensor (the others are read as usual). */
    uint8_t held_mask;
    uint8_t unclocked;    /* lines left out of this tick's transfers */
    uint16_t hold_ticks;  /* ticks until held_mask is clocked again */
    uint8_t sclk_low_ticks; /* long resync: ticks until SCLK goes back high */
    uint16_t resync_in;   /* ticks until another garbage resync is allowed */
    uint16_t resync_backoff;
    uint16_t silent_in;   /* ticks until the fallback resync of a line reading all ones */
    uint32_t resyncs;     /* serial-port resyncs done (boot included) */
    uint32_t ticks_skipped; /* ticks after boot that read no sensor (S6.3 ticks_skipped) */
} sampler_t;

/* Ticks a runtime serial-port resync skips at 1 kHz (spec S6.1.8): 1 with the short resync
 * (MP_RESYNC_TIMING 0), 50 with the long one (1). */
#if MP_RESYNC_TIMING == 0
#define SAMPLER_RESYNC_SKIPPED_TICKS \
    ((uint16_t)((((uint32_t)1700u + 250u) * MP_TICK_HZ + 999999ul) / 1000000ul - 1u))
#else
#define SAMPLER_RESYNC_SKIPPED_TICKS                                                      \
    ((uint16_t)((((uint32_t)10000u + 250u) * MP_TICK_HZ + 999999ul) / 1000000ul +        \
                ((uint32_t)40000u * MP_TICK_HZ + 999999ul) / 1000000ul - 1u))
#endif

/* Starts with every sensor unknown: resyncs the bus, then the boot probe runs as ticks after
 * the wait (the power-up wait, or only tSIWTT when `warm`: after an external or watchdog
 * reset the chips stayed powered, so the motion they hold is kept, not read and dropped), so
 * boot can never hang on a missing sensor. */
void sampler_init(sampler_t *s, uint16_t cpi, bool warm);
void sampler_tick(sampler_t *s);
bool sampler_booted(const sampler_t *s);
/* Takes the interval's per-sensor state for one SAMPLE and starts a new interval. */
void sampler_take_frame(sampler_t *s, sampler_frame_sensor_t out[MP_N_SENSORS]);
/* Queue a resolution change (S8.4.cpi: its CONFIGURATION write within 3 write slots, later
 * by what was due at the command: a resync's read and held ticks, a lock, a PRODUCT_ID2 read,
 * the ID check; at most 6 + resync_skip_ticks ticks); false if cpi is not supported. */
bool sampler_set_cpi(sampler_t *s, uint16_t cpi);
uint16_t sampler_cpi(const sampler_t *s);
/* Whether the CONFIGURATION write of the last sampler_set_cpi is done (reads from the next
 * tick on are at the new cpi). After boot a SET_CPI that finds only the lock of the write set
 * before it pending waits for that lock (spec S8.4.cpi, 1.4), so one SET_CPI after another
 * cannot keep a set, and the init of a returning sensor merged into it, from ending. */
bool sampler_cpi_written(const sampler_t *s);
/* Sensor i's HEALTH counters (and, with i = 0, the sampler's own) to 0, so a caller can do
 * one sensor per critical section. */
void sampler_reset_counters(sampler_t *s, uint8_t i);

#endif /* MP_SAMPLER_H */
