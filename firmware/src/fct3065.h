/*
 * FCT3065-XY driver (PixArt PAW3204/PAW3205 register set), lock-step on a shared bus: every
 * transfer addresses ALL sensors at once. One SCLK edge clocks every chip, and one port read
 * samples every chip's SDIO, so all sensors are latched on the same edge (zero skew).
 * Knows registers and serial timing, nothing about scheduling (that is sampler.c).
 * Facts: shared/reference/fct3065.md.
 */
#ifndef MP_FCT3065_H
#define MP_FCT3065_H

#include <stdbool.h>
#include <stdint.h>

#include "mousepose_config.h"

/* Registers. */
#define FCT3065_REG_PRODUCT_ID1    0x00u
#define FCT3065_REG_PRODUCT_ID2    0x01u
#define FCT3065_REG_MOTION_STATUS  0x02u
#define FCT3065_REG_DELTA_X        0x03u
#define FCT3065_REG_DELTA_Y        0x04u
#define FCT3065_REG_OPERATION_MODE 0x05u
#define FCT3065_REG_CONFIGURATION  0x06u
#define FCT3065_REG_IMAGE_QUALITY  0x07u
#define FCT3065_REG_WRITE_PROTECT  0x09u

#define FCT3065_ADDR_WRITE 0x80u /* first byte bit 7: 1 = write, 0 = read */

/* MOTION_STATUS bits. */
#define FCT3065_MOTION_MOT   0x80u
#define FCT3065_MOTION_DYOVF 0x10u
#define FCT3065_MOTION_DXOVF 0x08u

/* PRODUCT_ID1: both values are seen on FCT3065 boards. */
#define FCT3065_PRODUCT_ID1_A 0x30u
#define FCT3065_PRODUCT_ID1_B 0x31u

/* Values written at init. */
#define FCT3065_OPERATION_MODE_INIT 0xA0u /* LED shutter on, sleep disabled (all known drivers) */
#define FCT3065_WRITE_PROTECT_UNLOCK 0x5Au
#define FCT3065_WRITE_PROTECT_LOCK   0x00u

/* Serial timing (PAW3204 datasheet; seed driver where noted). */
/* SCLK timing, a named build choice (MP_SCLK_TIMING in mousepose_config.h). The datasheet's
 * limits: SCLK <= 10 MHz (50 ns halves, below what one AVR instruction per edge can do at
 * 16 MHz), tHOLD >= 3 us, 100 us write recovery (kept by the sampler in both). SDIO is
 * sampled at the end of SCLK's high phase.
 * SLOW (default): 0.5 us of delay per half on top of ~2-8 cycles of port access (0.63-1.0 us
 *   halves, ~670 kHz), tHOLD 4 us: safe through BSS138 shifters, whose 10 kOhm pull-ups rise
 *   in ~0.5 us (for slower ones raise both halves to 1.0).
 * FAST: no delay beyond the port access (halves of 2-9 cycles, 125-560 ns), tHOLD 3.25 us (8 %
 *   above the datasheet's 3 us, for the resonator's tolerance and more): needs push-pull level
 *   shifting (74LVC245 / 74LVC1T45, TXS0108E) or direct 3.3 V wiring, never BSS138 modules. */
#define FCT3065_SCLK_SLOW 0
#define FCT3065_SCLK_FAST 1
#if MP_SCLK_TIMING == FCT3065_SCLK_FAST
#define FCT3065_T_SCLK_LOW_US   0.0  /* SCLK low half period, beyond the port access */
#define FCT3065_T_SCLK_HIGH_US  0.0  /* SCLK high half period; SDIO sampled at its end */
#define FCT3065_T_HOLD_US       3.25 /* tHOLD >= 3 us: read address -> first data clock */
#elif MP_SCLK_TIMING == FCT3065_SCLK_SLOW
#define FCT3065_T_SCLK_LOW_US   0.5
#define FCT3065_T_SCLK_HIGH_US  0.5
#define FCT3065_T_HOLD_US       4.0
#else
#error "MP_SCLK_TIMING must be FCT3065_SCLK_SLOW (0) or FCT3065_SCLK_FAST (1)"
#endif
_Static_assert(FCT3065_T_HOLD_US >= 3.0, "tHOLD below the datasheet's 3 us");
/* Serial-port resync, a named build choice (MP_RESYNC_TIMING in mousepose_config.h):
 * SHORT (default): the PAW3204 datasheet's SCLK low tRESYNC >= 1 us (2 us used), then the bus
 *   idle tSIWTT = 1.7 ms: one skipped tick at 1 kHz.
 * LONG (fallback for a chip that does not answer after the short one): one vendor SDK's
 *   FCT3065 resync, SCLK low 10 ms then high 40 ms before the next access. On the shared
 *   SCLK every sensor waits with it: 50 skipped ticks at 1 kHz per resync. */
#define FCT3065_RESYNC_SHORT 0
#define FCT3065_RESYNC_LONG  1
#define FCT3065_T_RESYNC_US     2.0  /* tRESYNC >= 1 us: SCLK low pulse of a port resync */
#define FCT3065_T_RESYNC_LONG_LOW_US  10000ul /* vendor SDK: SCLK low */
#define FCT3065_T_RESYNC_LONG_HIGH_US 40000ul /* vendor SDK: SCLK high before the next access */
#define FCT3065_T_SIWTT_US      1700ul   /* tSIWTT: bus idle after resync, normal mode */
#define FCT3065_T_SIWTT_SLEEP_US 320000ul /* tSIWTT from sleep: used after power-up (seed) */
#define FCT3065_T_WRITE_RECOVERY_US 100u /* after a write, before the next access (seed) */

/* CONFIGURATION resolution codes, vendor table order: 800 / 1000 / 1300 / 1600 CPI. */
#define FCT3065_CPI_COUNT 4u
extern const uint16_t fct3065_cpi_table[FCT3065_CPI_COUNT];
/* Index of cpi in the table, or -1 if the chip has no such resolution. */
int8_t fct3065_cpi_code(uint16_t cpi);

/* Raw result of one lock-step read: raw[b] is the SDIO port sampled for data bit 7-b. */
typedef struct {
    uint8_t raw[8];
} fct3065_read_t;

void fct3065_init_bus(void);
/* Read register reg of every sensor. The bus is left idle (SCLK high, SDIO released).
 * Lines in `quiet` (faulted sensors) are sent address 0x00 instead of reg, so every read
 * transfer probes their PRODUCT_ID1 whatever the others read. */
void fct3065_read_all(uint8_t reg, fct3065_read_t *out, uint8_t quiet);
/* The same for MOTION_STATUS, the read that latches every chip's deltas, at a constant delay
 * after the tick's start (bus_latch_align / bus_latch_done, spec S6.1.2). */
void fct3065_read_motion_all(fct3065_read_t *out, uint8_t quiet);
/* A tick that reads no motion (bus held idle, or the warm boot's probe): no latch to align,
 * the interrupts the tick's start held off may run. */
void fct3065_idle_tick(void);
/* After the tick's last transfer (the burst that fct3065_read_motion_all began). */
void fct3065_burst_end(void);
/* Every sensor's byte out of a lock-step read (done after the bus transfer, so it costs no
 * bus time and no skew). */
void fct3065_unpack(const fct3065_read_t *r, uint8_t out[MP_N_SENSORS]);
/* The same with the lines outside `keep` read as 0 (bit-plane AND before the transpose). */
void fct3065_unpack_masked(const fct3065_read_t *r, uint8_t keep, uint8_t out[MP_N_SENSORS]);
/* Write value to register reg of every sensor. The caller keeps FCT3065_T_WRITE_RECOVERY_US
 * before the next access (the sampler does one write per tick, at its end). */
void fct3065_write_all(uint8_t reg, uint8_t value);
/* Clock wiring (MP_WIRING): with one SCLK per sensor (2) the resyncs below act on `lines`
 * alone and the lines can be left out of the transfers (fct3065_clock_only); on the shared
 * SCLK (0) every resync is every chip's, and `lines` is ignored. */
#define FCT3065_CLOCK_PER_LINE (MP_WIRING == 2)
/* First half of a short serial-port resync (SCLK high -> low for tRESYNC -> high). The caller
 * keeps the lines idle for FCT3065_T_SIWTT_US (or the sleep value) before their next access:
 * fct3065_clock_only without them, on the shared SCLK no transfer at all. */
void fct3065_resync_start(uint8_t lines);
/* The long resync in two calls, ticks apart: SCLK low (SDIO released), then back high. */
void fct3065_resync_low(uint8_t lines);
void fct3065_resync_high(uint8_t lines);
/* From now on the transfers clock only the lines in `clocked` (the others idle high); a no-op
 * on the shared SCLK. */
void fct3065_clock_only(uint8_t clocked);
bool fct3065_product_id_ok(uint8_t product_id1);

/* Bit-planes: checks on every sensor at once, straight from a read's raw port samples (bit i
 * of the result is sensor i), no unpacking. A line nobody drives reads all ones through the
 * pull-up. */
static inline uint8_t fct3065_ones_mask(const fct3065_read_t *r)
{
    return (uint8_t)(r->raw[0] & r->raw[1] & r->raw[2] & r->raw[3] & r->raw[4] & r->raw[5] &
                     r->raw[6] & r->raw[7]);
}
/* Sensors whose byte is PRODUCT_ID1_A or _B (0x30 / 0x31: 0011 000x, MSB first in raw[0]). */
_Static_assert((FCT3065_PRODUCT_ID1_A ^ FCT3065_PRODUCT_ID1_B) == 0x01u &&
                   (FCT3065_PRODUCT_ID1_A & 0xFEu) == 0x30u, "bit-plane ID check");
static inline uint8_t fct3065_id_ok_mask(const fct3065_read_t *r)
{
    return (uint8_t)(~r->raw[0] & ~r->raw[1] & r->raw[2] & r->raw[3] & ~r->raw[4] &
                     ~r->raw[5] & ~r->raw[6]);
}
/* Sensors whose byte has bit `bit` (0..7) set. */
static inline uint8_t fct3065_bit_mask(const fct3065_read_t *r, uint8_t bit)
{
    return r->raw[7u - bit];
}

#endif /* MP_FCT3065_H */
