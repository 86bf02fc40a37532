/*
 * The gyro layer: finds the chip (WHO_AM_I of each known chip at each of its addresses, one
 * probe per tick), configures it (one register write per tick), then reads its three rates on
 * every tick and adds them to cumulative sums, like the mice's counts (protocol/spec.md
 * S6.1.9). Every bus access is one TWI transaction started by gyro_tick() after the mice's
 * reads and collected by the next gyro_tick(), so the gyro never waits inside a tick and the
 * mice's schedule does not change. A failed or unfinished transaction (unplugged, stuck bus)
 * costs that tick's reading and starts the probe again: a replugged chip, which powers up
 * asleep, is found and configured again within a few ticks plus its start-up time.
 */
#ifndef MP_GYRO_H
#define MP_GYRO_H

#include <stdbool.h>
#include <stdint.h>

#include "gyro_chip.h"
#include "messages.h"
#include "mousepose_config.h"

typedef struct {
    const gyro_chip_t *chip; /* the chip found; NULL while probing */
    uint8_t addr;            /* its 7-bit address */
    uint8_t who_am_i;        /* what the last probe that was answered read (0: none) */
    uint8_t phase;           /* GYRO_PHASE_* (gyro.c) */
    uint8_t pending;         /* what the transaction on the bus is (gyro.c) */
    uint8_t probe;           /* next probe candidate */
    uint8_t step;            /* next init write */
    bool absent;             /* a whole probe round found no chip */
    bool found_once;         /* a chip was OK once since boot (later returns are REINITs) */
    uint16_t wait;           /* start-up readings left to discard */
    uint16_t same;           /* readings in a row equal to the one before */
    uint8_t w[2], r[6], last[6];
    uint8_t st;              /* MP_GYRO_ST_* bits of the current frame interval */
    bool notok;              /* a tick of the interval summed no reading */
    bool notok_run;          /* the last tick summed no reading */
    int32_t sum[3];          /* x, y, z: cumulative raw readings since boot, wrapping */
    uint16_t reinits;        /* returns to OK after a fault */
    uint32_t read_errors;    /* ticks without a valid reading after the first OK */
} gyro_t;

void gyro_init(gyro_t *g);
/* Once per tick, after the mice's reads: the reading of the previous tick's transaction
 * into the sums, then the next transaction. */
void gyro_tick(gyro_t *g);
/* The interval's gyro block for one SAMPLE (out may be NULL: the interval just restarts). */
void gyro_take_frame(gyro_t *g, mp_sample_gyro_t *out);

#endif
