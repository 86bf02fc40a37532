/*
 * Model of N FCT3065 (PAW3204/3205-family) sensors, each with its own SDIO line, driven by
 * SCLK edges: on one shared SCLK (fct3065_model_sclk) or each chip on its own SCLK line
 * (fct3065_model_sclk_lines: one SCLK per sensor, firmware MP_WIRING 2). Time is in nanoseconds, supplied by the caller, so the same model
 * runs behind the firmware's host-test fake port and behind simavr's pins (the virtual rig).
 *
 * It checks the host's timing against the datasheet (SCLK half periods, tHOLD, write recovery)
 * and counts
 * violations, so a test can assert the firmware keeps the limits, and records the instant
 * each sensor latched MOTION_STATUS, from which the inter-sensor skew is measured.
 */
#ifndef FCT3065_MODEL_H
#define FCT3065_MODEL_H

#include <stdbool.h>
#include <stdint.h>

#define FCT3065_MODEL_MAX 8

/* Limits the model enforces (ns); the firmware's FCT3065_T_* must keep them. */
#define FCT3065_MODEL_T_HOLD_NS            3000u   /* tHOLD >= 3 us */
/* SCLK <= 10 MHz: each half period >= 50 ns. A rig's wiring can need more (a BSS138 shifter's
 * pull-up rises in ~0.5 us): fct3065_model_t.t_sclk_half_min_ns. */
#define FCT3065_MODEL_T_SCLK_HALF_NS       50u
#define FCT3065_MODEL_T_SIWTT_NS           1700000u /* serial-port idle reset (resync) */
#define FCT3065_MODEL_T_WRITE_RECOVERY_NS  100000u /* after a write */

typedef struct {
    bool present;           /* plugged in and powered */
    uint8_t product_id1, product_id2;
    uint8_t quality;
    uint8_t operation_mode, configuration, write_protect;
    int32_t motion_x, motion_y; /* motion not yet latched, in counts */
    int8_t delta_x, delta_y;    /* latched by the last MOTION_STATUS read, cleared on read */
    /* serial port */
    uint8_t nbits;          /* bits of the current transfer clocked so far, 0..15 */
    uint8_t shift;
    uint8_t addr;
    bool write;
    uint8_t out;
    bool driving;
    uint8_t level;          /* SDIO level when driving */
    uint64_t last_edge_ns;
    uint64_t addr_done_ns;
    uint64_t write_done_ns;
    bool after_write;
    bool synced;            /* bit counting started at a transfer boundary */
    /* observations */
    uint64_t motion_latch_ns;  /* last MOTION_STATUS latch (8th address bit, rising edge) */
    uint32_t motion_latches;
    uint32_t reads, writes;
    uint32_t thold_violations, recovery_violations, contention;
    uint32_t sclk_violations; /* SCLK half periods shorter than t_sclk_half_min_ns */
    uint32_t overflows;
} fct3065_model_sensor_t;

typedef struct {
    int n;
    bool sclk;              /* current level of the shared SCLK (fct3065_model_sclk) */
    uint64_t last_edge_ns;  /* last edge of the shared SCLK */
    uint8_t line_sclk;      /* each chip's SCLK level, bit i = sensor i */
    uint64_t line_edge_ns[FCT3065_MODEL_MAX]; /* last edge on sensor i's SCLK */
    bool pullups;           /* host pull-ups on released lines */
    /* shortest SCLK half period the chips (and the wiring to them) take: the datasheet's
     * FCT3065_MODEL_T_SCLK_HALF_NS unless a test models slower level shifters */
    uint32_t t_sclk_half_min_ns;
    fct3065_model_sensor_t s[FCT3065_MODEL_MAX];
} fct3065_model_t;

void fct3065_model_init(fct3065_model_t *m, int n, bool pullups);
/* Plug (power up, registers at reset values) or unplug sensor i at time t_ns. */
void fct3065_model_plug(fct3065_model_t *m, int i, bool present, uint64_t t_ns);
/* Motion of sensor i over the floor, in counts, since the last call. */
void fct3065_model_move(fct3065_model_t *m, int i, int32_t dx, int32_t dy);
/* SCLK changed to `level` at t_ns; host_ddr/host_port: which SDIO lines the host drives and
 * to what (bit i = sensor i). */
void fct3065_model_sclk(fct3065_model_t *m, bool level, uint8_t host_ddr, uint8_t host_port,
                        uint64_t t_ns);
/* The SCLK lines of the sensors in `lines` are at `level` at t_ns: each chip whose own line
 * changed sees an edge, the others nothing. */
void fct3065_model_sclk_lines(fct3065_model_t *m, uint8_t lines, bool level, uint8_t host_ddr,
                              uint8_t host_port, uint64_t t_ns);
/* Levels on the SDIO lines: sensors' outputs, else the host's drive, else pull-up/low. */
uint8_t fct3065_model_sdio(const fct3065_model_t *m, uint8_t host_ddr, uint8_t host_port);
/* Mask of sensors driving their SDIO line now. */
uint8_t fct3065_model_driving(const fct3065_model_t *m);

#endif /* FCT3065_MODEL_H */
