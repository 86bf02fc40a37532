/*
 * The virtual rig's simavr side: the firmware ELF on a simulated ATmega2560 or ATmega328P,
 * FCT3065 models on the SDIO port pins and the shared SCLK pin (or, built with MP_WIRING=2, each
 * model on its own SCLK pin), UART0 captured (and fed), and
 * probes that time every tick from pin edges in exact CPU cycles.
 *
 * Pins and MCU come from firmware/include/mousepose_config.h and its board header (compiled
 * with -DMP_BOARD_NANO for the 328P), so the rig always matches the build of its board.
 */
#ifndef SIM_RIG_H
#define SIM_RIG_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "fct3065_model.h"
#include "mpu6050_model.h"
#include "mousepose_config.h"

struct avr_t;

#define SIM_RIG_PROF_WORDS (MP_BOARD_FLASH_BYTES / 2u) /* the board's whole flash */
#define SIM_RIG_MAX_TICKS 65536 /* 65 s at 1 kHz: a 60 s soak */
/* The vector number of TIMER1_COMPA, the firmware's tick: counting its ISRs gives the device
 * clock (t_us = ISRs since reset x tick period) without reading firmware RAM. */
#define SIM_RIG_TICK_VECTOR MP_BOARD_TICK_VECTOR_NUM

/* One tick, as seen on the pins: busy probe high..low, the SCLK edges inside it. */
typedef struct {
    uint64_t busy_start, busy_end;      /* cycles */
    uint64_t first_edge, motion_end, last_edge;
    uint32_t edges;
    uint64_t latch_min_ns, latch_max_ns; /* MOTION_STATUS latch instants of present sensors */
    uint32_t latches;
    uint64_t compare_cycle;             /* the timer compare that started this tick */
} sim_rig_tick_t;

typedef struct sim_rig sim_rig_t;
/* Called when a tick's busy probe falls (its work done). */
typedef void (*sim_rig_tick_fn)(sim_rig_t *rig, void *ctx);

struct sim_rig {
    struct avr_t *avr;
    uint32_t f_cpu;
    fct3065_model_t sensors;
    /* motion each sensor makes per millisecond, in counts */
    int32_t move_dx[FCT3065_MODEL_MAX], move_dy[FCT3065_MODEL_MAX];
    /* UART0 */
    uint8_t *uart_out;
    size_t uart_len, uart_cap;
    /* probes */
    bool sclk, busy, framing;
    bool sclk_lines_level;              /* level of the last SCLK edge (any line) */
    uint64_t framing_since;
    uint64_t framing_min, framing_max, framing_sum; /* main-loop framing pulses, cycles */
    uint32_t framing_n;
    sim_rig_tick_t ticks[SIM_RIG_MAX_TICKS];
    uint32_t nticks;
    /* Truth for exactness tests, per sensor: the sum of every delta the chip latched on a
     * MOTION_STATUS read (what a perfect firmware adds up, mod 2^32) and of the motion fed
     * in while plugged (differs from it only by what saturation lost). */
    uint32_t reported_x[FCT3065_MODEL_MAX], reported_y[FCT3065_MODEL_MAX];
    uint32_t fed_x[FCT3065_MODEL_MAX], fed_y[FCT3065_MODEL_MAX];
    /* fed_* as they were at the sensor's last MOTION_STATUS latch */
    uint32_t latched_fed_x[FCT3065_MODEL_MAX], latched_fed_y[FCT3065_MODEL_MAX];
    /* Device clock: TIMER1_COMPA ISRs run since the last reset, and at the current tick's
     * start (the firmware's t_us of that tick is this times the tick period). */
    uint32_t isr_ticks, tick_isr_ticks;
    bool isr_pending;
    uint64_t first_isr_cycle;   /* first ISR after the first power-up (0: none yet) */
    uint64_t compare_cycle;     /* when the tick vector was last raised (timer compare) */
    /* Per sensor: its last MOTION_STATUS latch and the longest interval between two of its
     * latches since sim_rig_gaps_from (a plug or unplug restarts the sensor's interval). */
    uint64_t last_latch_ns[FCT3065_MODEL_MAX], latch_gap_max_ns[FCT3065_MODEL_MAX];
    uint32_t latch_gaps_over[FCT3065_MODEL_MAX]; /* intervals > 1.1 tick periods */
    uint64_t gaps_from_ns, gap_limit_ns;
    uint32_t resets;            /* avr resets done by sim_rig_reset */
    uint32_t uart_flags;
    uint32_t rx_cycles_per_byte; /* sim_rig_send_at pacing; 0: the line rate (10 bits) */
    struct avr_uart_t *uart0; /* for sim_rig_fix_uart */
    sim_rig_tick_fn on_tick_end;
    void *tick_ctx;
    /* Optional profile: CPU cycles spent at each flash word address (instruction), counted
     * from cycle prof_from on (interrupt entries count to the instruction they interrupt). */
    uint64_t *prof;
    uint64_t prof_from;
    /* Lowest stack pointer seen (every instruction): the stack's high-water mark. */
    uint16_t sp_min;
    /* The MPU-6050 on the TWI (sim_rig_imu; imu.attached false: no chip model on the bus). */
    mpu6050_model_t imu;
};

/* Loads the ELF; n sensors on the bus, all plugged in. false (message on stderr) on failure. */
bool sim_rig_init(sim_rig_t *rig, const char *elf_path, int n_sensors);
void sim_rig_plug(sim_rig_t *rig, int sensor, bool present);
/* An emulated MPU-6050 (kind: MPU6050_MODEL_*) on the TWI (a gyro build's bus; present false:
 * nobody answers). The
 * harness feeds it with mpu6050_model_sample() once per millisecond. */
void sim_rig_imu(sim_rig_t *rig, bool present, int kind);
/* After every instruction of a rig with the IMU attached (sim_rig_run does it). */
static inline void sim_rig_after_step(sim_rig_t *rig)
{
    if (rig->imu.attached) mpu6050_model_after_step(&rig->imu);
}
/* Bytes into the firmware's UART0 receiver at the given cycle. */
void sim_rig_send_at(sim_rig_t *rig, uint64_t cycle, const uint8_t *bytes, size_t len);
/* Runs until the cycle counter reaches `cycles`; false if the CPU crashed or stopped. */
bool sim_rig_run(sim_rig_t *rig, uint64_t cycles);
uint64_t sim_rig_cycle(const sim_rig_t *rig);
/* Floor motion under sensor i, in counts (lost while it is unplugged, as on a real chip). */
void sim_rig_move(sim_rig_t *rig, int sensor, int32_t dx, int32_t dy);
/* simavr 1.6 counts a parity bit in every UART byte (11 bit times for 8N1: 1 Mbaud carries
 * 90.9 bytes/ms, not 100, and N = 8 at 1000 SAMPLE/s no longer fits). This sets UART0's byte
 * time to start + data + stop bits. simavr recomputes it when the baud rate is written, so
 * call it after that, e.g. periodically. */
void sim_rig_fix_uart(sim_rig_t *rig);
/* External reset (the reset pin): the firmware reboots with EXTRF set; sensors stay powered.
 * Cycle timers are cleared by simavr (sim_rig_send_at's pending bytes are lost). */
void sim_rig_reset(sim_rig_t *rig);

#endif
