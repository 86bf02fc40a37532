/*
 * The sensor bus as seen by the FCT3065 driver: one shared SCLK line (or, MP_WIRING 2, one SCLK
 * per sensor, the bits of one port) and up to 8 SDIO lines that are the bits of one port. On the AVR these are direct port accesses (one instruction
 * each: the point of the design); host tests (MP_HOST_TEST) link a fake port that drives a
 * model of N sensors instead.
 */
#ifndef MP_BUS_PORT_H
#define MP_BUS_PORT_H

#include <stdint.h>

#include "mousepose_config.h"

/* Released SDIO lines: pull-ups on the sensor bits (unused bits of the port always pulled up,
 * so they never float). */
#if MP_SDIO_PULLUPS
#define MP_SDIO_IDLE 0xFFu
#else
#define MP_SDIO_IDLE ((uint8_t)~MP_SENSOR_MASK)
#endif

#ifdef MP_HOST_TEST

void bus_init(void);
void bus_sclk_low(void);
void bus_sclk_high(void);
/* MP_WIRING 2 only: from now on bus_sclk_low/high move only the lines in `clocked`; the others
 * stay high, or low if in `low`; the lines take those levels at once. */
void bus_sclk_select(uint8_t clocked, uint8_t low);
void bus_sdio_drive(uint8_t level_bits); /* host drives every sensor line: level_bits & mask */
void bus_sdio_release(void);             /* host stops driving; pull-ups per MP_SDIO_PULLUPS */
uint8_t bus_sdio_get(void);              /* one read of all SDIO lines */
/* The board's tick timing: nothing on the host. */
static inline void bus_burst_begin(void) {}
static inline void bus_latch_done(void) {}
static inline void bus_burst_end(void) {}
void bus_delay_ns(uint32_t ns);
#define BUS_DELAY_US(us) bus_delay_ns((uint32_t)((us) * 1000.0))

#else /* AVR */

#include <avr/io.h>
#include <util/delay.h>

#define MP_CAT_(a, b) a##b
#define MP_CAT(a, b) MP_CAT_(a, b)
#define MP_SDIO_PORTR MP_CAT(PORT, MP_SDIO_PORT_ID)
#define MP_SDIO_DDRR  MP_CAT(DDR, MP_SDIO_PORT_ID)
#define MP_SDIO_PINR  MP_CAT(PIN, MP_SDIO_PORT_ID)
#define MP_SCLK_PORTR MP_CAT(PORT, MP_SCLK_PORT_ID)
#define MP_SCLK_DDRR  MP_CAT(DDR, MP_SCLK_PORT_ID)

#if MP_WIRING == 2
/* One SCLK per sensor: sensor i's on bit MP_SCLKS_SHIFT + i. Each edge is one `out` of a
 * precomputed port value, so every clocked line moves in the same cycle (zero skew) and a held
 * line keeps its level. The port's other bits are written high (boards/: nothing else there
 * but the 328P's UART pins, which the USART owns). Only the driver includes this header. */
#define MP_SCLKS_PORTR MP_CAT(PORT, MP_SCLKS_PORT_ID)
#define MP_SCLKS_DDRR  MP_CAT(DDR, MP_SCLKS_PORT_ID)
#define MP_SCLKS_LINES(m) ((uint8_t)((uint8_t)((m) & MP_SENSOR_MASK) << MP_SCLKS_SHIFT))
_Static_assert(MP_SCLKS_SHIFT + MP_N_SENSORS <= 8, "SCLK lines beyond the port");
static uint8_t bus_sclk_lo_val = (uint8_t)~MP_SCLKS_LINES(0xFFu), bus_sclk_hi_val = 0xFFu;
static inline void bus_sclk_low(void) { MP_SCLKS_PORTR = bus_sclk_lo_val; }
static inline void bus_sclk_high(void) { MP_SCLKS_PORTR = bus_sclk_hi_val; }
static inline void bus_sclk_select(uint8_t clocked, uint8_t low)
{
    bus_sclk_hi_val = (uint8_t)~MP_SCLKS_LINES(low);
    bus_sclk_lo_val = (uint8_t)(bus_sclk_hi_val & (uint8_t)~MP_SCLKS_LINES(clocked));
    MP_SCLKS_PORTR = bus_sclk_hi_val;
}
static inline void bus_sclk_init(void)
{
    MP_SCLKS_PORTR = 0xFFu; /* every SCLK idles high */
    MP_SCLKS_DDRR |= MP_SCLKS_LINES(0xFFu);
}
#else
static inline void bus_sclk_low(void) { MP_SCLK_PORTR &= (uint8_t)~(1u << MP_SCLK_BIT); }
static inline void bus_sclk_high(void) { MP_SCLK_PORTR |= (uint8_t)(1u << MP_SCLK_BIT); }
static inline void bus_sclk_init(void)
{
    MP_SCLK_PORTR |= (uint8_t)(1u << MP_SCLK_BIT); /* SCLK idles high */
    MP_SCLK_DDRR |= (uint8_t)(1u << MP_SCLK_BIT);
}
#endif
static inline void bus_init(void)
{
    bus_sclk_init();
    MP_SDIO_DDRR = 0;
    MP_SDIO_PORTR = MP_SDIO_IDLE;
}
static inline void bus_sdio_drive(uint8_t level_bits)
{
    /* PORT before DDR: the line goes straight to its level, never glitching through 0. */
    MP_SDIO_PORTR = (uint8_t)((level_bits & MP_SENSOR_MASK) | (uint8_t)~MP_SENSOR_MASK);
    MP_SDIO_DDRR = MP_SENSOR_MASK;
}
static inline void bus_sdio_release(void)
{
    MP_SDIO_DDRR = 0;
    MP_SDIO_PORTR = MP_SDIO_IDLE;
}
static inline uint8_t bus_sdio_get(void) { return MP_SDIO_PINR; }

/* A tick's burst on the MCU's tick interrupt: see board.h. */
#include "board.h"
static inline void bus_burst_begin(void) { board_burst_begin(); }
static inline void bus_latch_done(void) { board_latched(); }
static inline void bus_burst_end(void) { board_burst_end(); }
/* A zero delay (the FAST SCLK timing) is no instruction at all. */
#define BUS_DELAY_US(us) \
    do {                 \
        if ((us) > 0.0)  \
            _delay_us(us); \
    } while (0)

#endif /* MP_HOST_TEST */

#endif /* MP_BUS_PORT_H */
