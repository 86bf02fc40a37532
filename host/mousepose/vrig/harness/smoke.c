/*
 * Firmware smoke run in simavr (firmware issue 3; the virtual-rig issue grows this):
 *
 *   smoke FIRMWARE.elf N_SENSORS CYCLES UART_OUT [--missing I]... [--send CYCLE HEX]...
 *         [--measure-from CYCLE] [--plug CYCLE I 0|1]... [--pid I ID1] [--ticks FILE]
 *         [--profile FILE]   (cycles per instruction address over the measured span)
 *         [--rx-bytes-per-ms N]   (--send pacing; default the line rate, 100 bytes/ms)
 *         [--sclk-min-ns NS]   (shortest SCLK half period the chips take; default 50 ns)
 *         [--imu]   (an emulated MPU-6050 on the TWI: a gyro build's bus; it turns at 10 dps
 *                    plus a deterministic +-15 LSB noise, one internal sample per ms)
 *         [--imu-plug CYCLE 0|1]...   (unplug / replug it)
 *
 * Boots the ELF with N modelled sensors (each moving i+1, -(i+1) counts per ms), runs CYCLES
 * CPU cycles, writes every UART0 byte to UART_OUT and prints `key value` lines: the timing of
 * the ticks from --measure-from on (default: the second half of the run), measured in cycles from the busy-probe and SCLK pin
 * edges (the tick runs in the timer interrupt), the main loop's framing time per pass (frame
 * probe pin), the MOTION_STATUS latch skew between sensors, its delay after the timer compare
 * that started the tick, each sensor's longest interval between two of its latches (a sensor
 * never unplugged is "healthy"), and the datasheet-timing checks.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/sim_avr.h>
#include <simavr/sim_cycle_timers.h>

#include "sim_rig.h"

static sim_rig_t rig;

typedef struct {
    int sensor, present;
} plug_t;

static avr_cycle_count_t on_plug(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr;
    (void)when;
    plug_t *p = param;
    sim_rig_plug(&rig, p->sensor, p->present != 0);
    return 0;
}

/* The emulated gyro's input: 10 dps about z (1310 LSB at +-250 dps) plus a noise from a fixed
 * LCG on every axis, so the firmware never sees a frozen reading. */
static avr_cycle_count_t on_imu_sample(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr;
    (void)param;
    static uint32_t lcg = 12345u;
    int32_t raw[3];
    for (int a = 0; a < 3; a++) {
        lcg = lcg * 1664525u + 1013904223u;
        raw[a] = (int32_t)(lcg >> 27) - 15 + (a == 2 ? 1310 : 0);
    }
    mpu6050_model_sample(&rig.imu, raw);
    return when + rig.f_cpu / 1000u;
}

static avr_cycle_count_t on_imu_plug(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr;
    (void)when;
    mpu6050_model_plug(&rig.imu, (intptr_t)param != 0);
    return 0;
}

typedef struct {
    uint64_t min, max, sum;
    uint32_t n;
} stat_t;

static void add(stat_t *s, uint64_t v)
{
    if (s->n == 0 || v < s->min) s->min = v;
    if (s->n == 0 || v > s->max) s->max = v;
    s->sum += v;
    s->n++;
}

static void print_stat(const char *name, const stat_t *s)
{
    printf("%s_min %llu\n%s_max %llu\n%s_mean %.1f\n", name, (unsigned long long)s->min, name,
           (unsigned long long)s->max, name, s->n ? (double)s->sum / s->n : 0.0);
}

static size_t unhex(const char *h, uint8_t *out, size_t cap)
{
    size_t n = strlen(h) / 2;
    if (n > cap) n = cap;
    for (size_t i = 0; i < n; i++) {
        unsigned v;
        if (sscanf(h + 2 * i, "%2x", &v) != 1) return i;
        out[i] = (uint8_t)v;
    }
    return n;
}

int main(int argc, char **argv)
{
    if (argc < 5) {
        fprintf(stderr, "usage: %s ELF N CYCLES UART_OUT [--missing I] [--send CYCLE HEX] "
                        "[--measure-from CYCLE]\n", argv[0]);
        return 2;
    }
    int n = atoi(argv[2]);
    uint64_t cycles = strtoull(argv[3], NULL, 0);
    if (n < 1 || n > FCT3065_MODEL_MAX || !sim_rig_init(&rig, argv[1], n)) {
        return 2;
    }
    const char *ticks_path = NULL, *prof_path = NULL;
    int present = n;
    bool healthy[FCT3065_MODEL_MAX];
    for (int i = 0; i < n; i++) healthy[i] = true;
    uint64_t from = cycles / 2;
    for (int a = 5; a < argc; a++) {
        if (!strcmp(argv[a], "--missing") && a + 1 < argc) {
            int i = atoi(argv[++a]);
            sim_rig_plug(&rig, i, false);
            healthy[i] = false;
            present--;
        } else if (!strcmp(argv[a], "--plug") && a + 3 < argc) {
            plug_t *p = calloc(1, sizeof *p);
            uint64_t at = strtoull(argv[a + 1], NULL, 0);
            p->sensor = atoi(argv[a + 2]);
            p->present = atoi(argv[a + 3]);
            healthy[p->sensor] = false;
            avr_cycle_timer_register(rig.avr, at, on_plug, p);
            a += 3;
        } else if (!strcmp(argv[a], "--imu")) {
            sim_rig_imu(&rig, true, MPU6050_MODEL_MPU6050);
            avr_cycle_timer_register(rig.avr, rig.f_cpu / 1000u, on_imu_sample, NULL);
        } else if (!strcmp(argv[a], "--imu-plug") && a + 2 < argc && rig.imu.attached) {
            uint64_t at = strtoull(argv[a + 1], NULL, 0);
            avr_cycle_timer_register(rig.avr, at, on_imu_plug, (void *)(intptr_t)atoi(argv[a + 2]));
            a += 2;
        } else if (!strcmp(argv[a], "--rx-bytes-per-ms") && a + 1 < argc) {
            rig.rx_cycles_per_byte = rig.f_cpu / 1000u / (uint32_t)atoi(argv[++a]);
        } else if (!strcmp(argv[a], "--sclk-min-ns") && a + 1 < argc) {
            rig.sensors.t_sclk_half_min_ns = (uint32_t)strtoul(argv[++a], NULL, 0);
        } else if (!strcmp(argv[a], "--profile") && a + 1 < argc) {
            prof_path = argv[++a]; /* per instruction: byte address, cycles (measured span) */
            rig.prof = calloc(SIM_RIG_PROF_WORDS, sizeof *rig.prof);
        } else if (!strcmp(argv[a], "--ticks") && a + 1 < argc) {
            ticks_path = argv[++a]; /* per tick: compare cycle, latch delay ns, SCLK edges */
        } else if (!strcmp(argv[a], "--pid") && a + 2 < argc) {
            int i = atoi(argv[a + 1]);
            rig.sensors.s[i].product_id1 = (uint8_t)strtoul(argv[a + 2], NULL, 0);
            healthy[i] = false;
            a += 2;
        } else if (!strcmp(argv[a], "--measure-from") && a + 1 < argc) {
            from = strtoull(argv[++a], NULL, 0);
        } else if (!strcmp(argv[a], "--send") && a + 2 < argc) {
            uint8_t bytes[256];
            uint64_t at = strtoull(argv[a + 1], NULL, 0);
            sim_rig_send_at(&rig, at, bytes, unhex(argv[a + 2], bytes, sizeof bytes));
            a += 2;
        } else {
            fprintf(stderr, "bad argument %s\n", argv[a]);
            return 2;
        }
    }
    rig.gaps_from_ns = from * 1000000000ull / rig.f_cpu;
    rig.prof_from = from;
    rig.gap_limit_ns = 1100000000ull / 1000u; /* 1.1 ms: 1.1 periods of a 1 kHz tick */
    bool ok = sim_rig_run(&rig, cycles);

    if (prof_path) {
        FILE *pf = fopen(prof_path, "w");
        for (uint32_t w = 0; pf && w < SIM_RIG_PROF_WORDS; w++) {
            if (rig.prof[w]) fprintf(pf, "%u %llu\n", 2u * w, (unsigned long long)rig.prof[w]);
        }
        if (!pf || fclose(pf) != 0) {
            fprintf(stderr, "cannot write %s\n", prof_path);
            return 2;
        }
    }
    FILE *f = fopen(argv[4], "wb");
    if (!f || fwrite(rig.uart_out, 1, rig.uart_len, f) != rig.uart_len || fclose(f) != 0) {
        fprintf(stderr, "cannot write %s\n", argv[4]);
        return 2;
    }

    stat_t busy = {0}, bus = {0}, motion = {0}, edges = {0}, period = {0}, skew = {0};
    stat_t delay = {0};
    FILE *tf = ticks_path ? fopen(ticks_path, "w") : NULL;
    uint32_t idle_ticks = 0;
    for (uint32_t i = 0; i < rig.nticks; i++) {
        const sim_rig_tick_t *t = &rig.ticks[i];
        if (t->busy_start < from || t->busy_end == 0) continue;
        add(&busy, t->busy_end - t->busy_start);
        add(&edges, t->edges);
        if (i > 0) add(&period, t->busy_start - rig.ticks[i - 1].busy_start);
        if (t->edges >= 96) {
            add(&bus, t->last_edge - t->first_edge);
            add(&motion, t->motion_end - t->first_edge);
        }
        if (t->latches == (uint32_t)present && present > 0) {
            add(&skew, t->latch_max_ns - t->latch_min_ns);
        }
        uint64_t latch_delay = t->latches ? t->latch_min_ns - t->compare_cycle * 1000000000ull /
                                                                 rig.f_cpu : 0;
        if (tf) {
            fprintf(tf, "%llu %llu %u\n", (unsigned long long)t->compare_cycle,
                    (unsigned long long)latch_delay, t->edges);
        }
        if (t->latches > 0) {
            add(&delay, latch_delay);
        } else {
            idle_ticks++; /* no MOTION_STATUS read: a skipped tick */
        }
    }
    uint32_t thold = 0, recovery = 0, contention = 0, sclk = 0;
    for (int i = 0; i < n; i++) {
        sclk += rig.sensors.s[i].sclk_violations;
        thold += rig.sensors.s[i].thold_violations;
        recovery += rig.sensors.s[i].recovery_violations;
        contention += rig.sensors.s[i].contention;
    }
    printf("ran_ok %d\ncycles %llu\nf_cpu %u\nsensors %d\npresent %d\n", ok,
           (unsigned long long)sim_rig_cycle(&rig), rig.f_cpu, n, present);
    printf("ticks_total %u\nticks_measured %u\nuart_bytes %zu\n", rig.nticks, busy.n,
           rig.uart_len);
    /* the stack's deepest point: RAM end minus the lowest stack pointer (bytes) */
    printf("stack_bytes %u\nram_end %u\n", (unsigned)(rig.avr->ramend - rig.sp_min),
           (unsigned)rig.avr->ramend);
    print_stat("busy_cycles", &busy);
    print_stat("bus_cycles", &bus);
    print_stat("motion_read_cycles", &motion);
    print_stat("edges_per_tick", &edges);
    print_stat("tick_period_cycles", &period);
    print_stat("latch_skew_ns", &skew);
    if (tf) fclose(tf);
    print_stat("latch_delay_ns", &delay);
    printf("idle_ticks %u\n", idle_ticks);
    uint64_t gap_max = 0;
    uint32_t gaps_over = 0;
    for (int i = 0; i < n; i++) {
        printf("latch_gap_ns_max_%d %llu\nlatch_gaps_over_%d %u\n", i,
               (unsigned long long)rig.latch_gap_max_ns[i], i, rig.latch_gaps_over[i]);
        if (healthy[i]) {
            if (rig.latch_gap_max_ns[i] > gap_max) gap_max = rig.latch_gap_max_ns[i];
            gaps_over += rig.latch_gaps_over[i];
        }
    }
    printf("healthy_latch_gap_ns_max %llu\nhealthy_latch_gaps_over %u\n",
           (unsigned long long)gap_max, gaps_over);
    printf("framing_cycles_min %llu\nframing_cycles_max %llu\nframing_cycles_mean %.1f\n",
           (unsigned long long)rig.framing_min, (unsigned long long)rig.framing_max,
           rig.framing_n ? (double)rig.framing_sum / rig.framing_n : 0.0);
    printf("thold_violations %u\nrecovery_violations %u\ncontention %u\nsclk_violations %u\n",
           thold, recovery, contention, sclk);
    if (rig.imu.attached) {
        printf("imu_transactions %u\nimu_samples %u\nimu_nacked %u\nimu_reg_writes %u\n"
               "imu_powerups %u\n", rig.imu.transactions, rig.imu.samples, rig.imu.nacked,
               rig.imu.reg_writes, rig.imu.powerups);
    }
    return ok ? 0 : 1;
}
