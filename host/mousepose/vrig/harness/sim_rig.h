/*
 * The virtual rig's simavr side: the firmware ELF on a simulated ATmega2560, FCT3065 models on
 * the SDIO port pins and the shared SCLK pin, UART0 captured (and fed), and probes that time
 * every tick from pin edges in exact CPU cycles.
 *
 * Pins come from firmware/include/mousepose_config.h, so the rig always matches the build.
 */
#ifndef SIM_RIG_H
#define SIM_RIG_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "fct3065_model.h"

struct avr_t;

#define SIM_RIG_MAX_TICKS 8192

/* One tick, as seen on the pins: busy probe high..low, the SCLK edges inside it. */
typedef struct {
    uint64_t busy_start, busy_end;      /* cycles */
    uint64_t first_edge, motion_end, last_edge;
    uint32_t edges;
    uint64_t latch_min_ns, latch_max_ns; /* MOTION_STATUS latch instants of present sensors */
    uint32_t latches;
} sim_rig_tick_t;

typedef struct {
    struct avr_t *avr;
    uint32_t f_cpu;
    fct3065_model_t sensors;
    /* motion each sensor makes per millisecond, in counts */
    int32_t move_dx[FCT3065_MODEL_MAX], move_dy[FCT3065_MODEL_MAX];
    /* UART0 */
    uint8_t *uart_out;
    size_t uart_len, uart_cap;
    /* probes */
    bool sclk, busy;
    sim_rig_tick_t ticks[SIM_RIG_MAX_TICKS];
    uint32_t nticks;
} sim_rig_t;

/* Loads the ELF; n sensors on the bus, all plugged in. false (message on stderr) on failure. */
bool sim_rig_init(sim_rig_t *rig, const char *elf_path, int n_sensors);
void sim_rig_plug(sim_rig_t *rig, int sensor, bool present);
/* Bytes into the firmware's UART0 receiver at the given cycle. */
void sim_rig_send_at(sim_rig_t *rig, uint64_t cycle, const uint8_t *bytes, size_t len);
/* Runs until the cycle counter reaches `cycles`; false if the CPU crashed or stopped. */
bool sim_rig_run(sim_rig_t *rig, uint64_t cycles);
uint64_t sim_rig_cycle(const sim_rig_t *rig);

#endif
