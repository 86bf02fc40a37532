/*
 * mousepose firmware configuration: the ONE place for sensor count, pin map, rates and buffer
 * sizes. Every value can be overridden from the build (-DMP_N_SENSORS=8 in build_flags).
 *
 * Wiring (see firmware/README.md): sensor i's SDIO is bit i of one AVR port, so one port read
 * samples every sensor on the same SCLK edge; all sensors share one SCLK pin (the default) or
 * each has its own on one port (MP_WIRING below).
 */
#ifndef MOUSEPOSE_CONFIG_H
#define MOUSEPOSE_CONFIG_H

/* Firmware version reported in INFO (protocol/spec.md S6.2). */
#define MP_FW_MAJOR 1
#define MP_FW_MINOR 0
#define MP_FW_PATCH 0

/* 32 bits of the source commit, injected by platformio.ini; 0 when built outside git. */
#ifndef MP_BUILD_ID
#define MP_BUILD_ID 0
#endif

/* Number of FCT3065 sensors, 1..8. Sensor i is on SDIO port bit i. */
#ifndef MP_N_SENSORS
#define MP_N_SENSORS 3
#endif

/* The board: its pins, MCU facts and buffer sizes, each in its one header (boards/). The 328P
 * builds (platformio.ini) define MP_BOARD_NANO; everything else is the MEGA 2560. */
#if defined(MP_BOARD_NANO)
#include "boards/nano328p.h"
#else
#include "boards/mega2560.h"
#endif
#if defined(__AVR__) && (defined(__AVR_ATmega328P__) != defined(MP_BOARD_NANO))
#error "the board header does not match -mmcu (MP_BOARD_NANO is for the ATmega328P)"
#endif
/* Enable the AVR's pull-ups on released SDIO lines, so a missing sensor reads 0xFF (S6.1.8). */
#ifndef MP_SDIO_PULLUPS
#define MP_SDIO_PULLUPS 1
#endif

/* Gyro (protocol 1.4, S6.1.9): 0 = none (the default: SAMPLE bytes as in 1.3), 1 = an I2C gyro
 * on the board's hardware TWI (MEGA D20 SDA / D21 SCL; 328P A4 SDA / A5 SCL), found at run time
 * by WHO_AM_I among the chips of src/gyro.c (MPU-6050, LSM6DSO, LSM6DS3) and read every tick.
 * A build flag, not a run-time probe: a gyro build's SAMPLEs always carry the gyro block (its
 * status says MISSING when no chip answers), so the wire layout never depends on what the
 * probe found (platformio.ini envs *_gyro). */
#ifndef MP_GYRO
#define MP_GYRO 0
#endif
#ifndef MP_GYRO_I2C_HZ
#define MP_GYRO_I2C_HZ 400000ul /* fast mode: a 6-byte rate read in ~300 us of bus time */
#endif
/* A reading that does not change in any axis for this long is STUCK (S6.1.9). */
#ifndef MP_GYRO_STUCK_MS
#define MP_GYRO_STUCK_MS 100u
#endif

/* Sampler tick (S7.1): Timer1 CTC, 16 MHz / 8 = 2 MHz counts, so tick_hz must divide 2 MHz. */
#ifndef MP_TICK_HZ
#define MP_TICK_HZ 1000u
#endif
/* MOTION_STATUS latch (spec S6.1.2): the tick's first transfer starts this many CPU cycles
 * after the tick's timer compare, whatever delayed the tick's entry. It must be later than
 * the worst such path: an interrupt that runs at the compare (~65 cycles), the tick's
 * prologue and loads with interrupts off (~135), then one receive interrupt (~60): ~260;
 * 360 leaves 100 cycles of margin (board_avr.c). The latch itself is one address byte
 * later: 37.4 us after the compare for every N. */
#ifndef MP_LATCH_ALIGN_CYCLES
#define MP_LATCH_ALIGN_CYCLES 360u
#endif
/* SAMPLE rate at boot (S7.2); SET_FRAME_RATE changes it at run time. Must divide MP_TICK_HZ.
 * Default per N so the line stays under ~80 % of what the UART can carry: a SAMPLE is
 * 13 + 10 N wire bytes (S9), and the tick holds the transmit interrupt off for its bus burst
 * (~14 % of the line at 1 kHz, board.h), so N <= 5 at 1000/s (63 %), N >= 6 at 500/s (N = 8:
 * 47 %). Counts are cumulative: the lower rate loses time resolution, no motion. */
#ifndef MP_FRAME_HZ
#if MP_N_SENSORS <= 5 - MP_GYRO /* the gyro block: 13 bytes more per SAMPLE */
#define MP_FRAME_HZ 1000u
#else
#define MP_FRAME_HZ 500u
#endif
#endif
/* Resolution at boot, one of 800, 1000, 1300, 1600 (S8.3). */
#ifndef MP_CPI
#define MP_CPI 1000u
#endif

/* UART0 (the board's USB bridge). 1000000 baud carries N = 8 at 1000 SAMPLE/s (S9). */
#ifndef MP_BAUD
#define MP_BAUD MP_BOARD_BAUD
#endif
/* TX ring: whole frames only (S7.5). Power of two, per board (boards/). */
#ifndef MP_TX_RING_SIZE
#define MP_TX_RING_SIZE MP_BOARD_TX_RING_SIZE
#endif
/* Command frame buffer: longer runs before a 0x00 are NAKed OVERSIZE (S8.3 asks >= 16). */
#define MP_CMD_BUF_SIZE 32u /* power of two (the OVERSIZE ring) */
/* HEALTH period (S7.6). */
#define MP_HEALTH_PERIOD_MS 1000u

/* SCLK timing (src/fct3065.h): 0 = SLOW (default), 0.5 us of delay per SCLK half period, tHOLD
 * 4 us: safe through BSS138 level shifters (firmware/README.md, "Slow shifters"); 1 = FAST, no
 * delay beyond the port access, tHOLD 3.25 us: the burst in about half the time, for
 * push-pull shifters (74LVC, TXS0108E) or direct 3.3 V wiring only. */
#ifndef MP_SCLK_TIMING
#define MP_SCLK_TIMING 0
#endif
/* Serial-port resync timing (src/fct3065.h): 0 = SHORT, the PAW3204's 1 us low / 1.7 ms idle
 * (one skipped tick at 1 kHz); 1 = LONG, the FCT3065 vendor SDK's 10 ms low / 40 ms high (50
 * skipped ticks: every sensor on the shared SCLK waits), the fallback for chips that do not
 * answer after the short one. */
#ifndef MP_RESYNC_TIMING
#define MP_RESYNC_TIMING 0
#endif
/* Serial-port resyncs for a faulted chip that answers garbage (neither all ones nor a valid
 * ID): the first at once, then no more often than this, doubling up to the cap, so a line
 * stuck low costs the healthy sensors at most one skipped tick per cap (spec S6.1.8). A line
 * that reads all ones (unplugged) is never resynced; a chip that answers its ID needs none. */
#ifndef MP_RESYNC_FIRST_MS /* (a host test may set both, e.g. test_cpi_bound.c) */
#if !defined(MP_RESYNC_TIMING) || MP_RESYNC_TIMING == 0
#define MP_RESYNC_FIRST_MS 16u
#define MP_RESYNC_MAX_MS   1024u
#else /* the long resync skips 50 ticks: at most one per 1 s doubling to 8 s */
#define MP_RESYNC_FIRST_MS 1024u
#define MP_RESYNC_MAX_MS   8192u
#endif
#endif
/* Fallback for a line that reads all ones: normally unplugged (a resync is pointless), but a
 * chip hot-plugged mid-transfer can come up out of step and silent; it is resynced once per
 * this period, at the price of one skipped (flagged) tick for the others. 0: never. */
#ifndef MP_RESYNC_SILENT_MS
#if !defined(MP_RESYNC_TIMING) || MP_RESYNC_TIMING == 0
#define MP_RESYNC_SILENT_MS 2048u
#else
#define MP_RESYNC_SILENT_MS 8192u
#endif
#endif

/* Sensor clock wiring, reported in INFO `wiring` (spec S6.2, S7.3):
 * 0 = SHARED_CLOCK (default): every sensor's SCLK on the one pin MP_SCLK_PORT_ID/MP_SCLK_BIT.
 * 2 = CLOCK_PER_SENSOR (protocol 1.3): sensor i's SCLK on bit MP_SCLKS_SHIFT + i of port
 *     MP_SCLKS_PORT_ID (board header). Every clock still moves with one port write (one `out`),
 *     so the latch skew stays zero, but a chip's clock can be held alone: its resync (short or
 *     long, MP_RESYNC_TIMING) skips no tick of the others (spec S6.1.8). */
#ifndef MP_WIRING
#define MP_WIRING 0
#endif
#if MP_WIRING != 0 && MP_WIRING != 2
#error "MP_WIRING must be 0 (SHARED_CLOCK: one SCLK pin) or 2 (CLOCK_PER_SENSOR: one SCLK per sensor)"
#endif
#if MP_WIRING == 2 && MP_N_SENSORS > MP_BOARD_SCLKS_MAX
#error "MP_WIRING=2 (one SCLK per sensor): this board's SCLK port has fewer free pins than MP_N_SENSORS"
#endif

#define MP_SENSOR_MASK ((uint8_t)((1u << MP_N_SENSORS) - 1u))

#if MP_N_SENSORS < 1 || MP_N_SENSORS > MP_BOARD_MAX_SENSORS
#error "MP_N_SENSORS must be 1..MP_BOARD_MAX_SENSORS (one SDIO port: 8 on the MEGA, 6 on the 328P)"
#endif
#if MP_GYRO != 0 && MP_GYRO != 1
#error "MP_GYRO must be 0 (no gyro) or 1 (an I2C gyro on the TWI)"
#endif
#if MP_GYRO && MP_N_SENSORS > MP_BOARD_MAX_SENSORS_WITH_GYRO
#error "with MP_GYRO the TWI pins are taken from the SDIO port: at most MP_BOARD_MAX_SENSORS_WITH_GYRO sensors"
#endif
#if (MP_TICK_HZ % MP_FRAME_HZ) != 0
#error "MP_FRAME_HZ must divide MP_TICK_HZ (spec S7.2)"
#endif
#if (2000000ul % MP_TICK_HZ) != 0 || MP_TICK_HZ > 4000u
#error "MP_TICK_HZ must divide 2 MHz and be <= 4 kHz"
#endif
#if (MP_CMD_BUF_SIZE & (MP_CMD_BUF_SIZE - 1u)) != 0
#error "MP_CMD_BUF_SIZE must be a power of two"
#endif
#if (MP_TX_RING_SIZE & (MP_TX_RING_SIZE - 1u)) != 0
#error "MP_TX_RING_SIZE must be a power of two"
#endif

#endif /* MOUSEPOSE_CONFIG_H */
