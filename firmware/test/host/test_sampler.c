/*
 * The sampler and FCT3065 driver, compiled for the host against the sensor model of the
 * virtual rig behind a fake port (fake_bus.c). Each case: Fixture / Act / Assert.
 */
#include <stdint.h>

#include "check.h"
#include "fake_bus.h"
#include "fct3065.h"
#include "protocol.h"
#include "sampler.h"

int check_failures;

#define TICK_NS (1000000000ull / MP_TICK_HZ)
#define BOOT_TICKS_MAX 400 /* power-up wait (320 ms) + probe + init writes, at 1 kHz */

static sampler_t s;
static sampler_frame_sensor_t frame[MP_N_SENSORS];
static uint64_t tick_no;

static void tick(void)
{
    fake_bus_advance_to(tick_no * TICK_NS);
    sampler_tick(&s);
    tick_no++;
    CHECK(fake_bus_now_ns < tick_no * TICK_NS, "tick %llu overran its period",
          (unsigned long long)tick_no);
}

static void ticks(int k)
{
    for (int i = 0; i < k; i++) tick();
}

static void boot(int n_present)
{
    fake_bus_reset(MP_N_SENSORS, n_present);
    tick_no = 0;
    sampler_init(&s, 1000, false);
    for (int i = 0; i < BOOT_TICKS_MAX && !sampler_booted(&s); i++) tick();
    CHECK(sampler_booted(&s), "boot did not finish in %d ticks", BOOT_TICKS_MAX);
    sampler_take_frame(&s, frame); /* the stream starts here, as in app.c */
}

static void take(void) { sampler_take_frame(&s, frame); }

/* Every scenario must keep the datasheet timing and never fight a sensor for SDIO. */
static void check_bus_clean(void)
{
    for (int i = 0; i < MP_N_SENSORS; i++) {
        const fct3065_model_sensor_t *m = &fake_bus_model.s[i];
        CHECK_EQ(m->thold_violations, 0);
        CHECK_EQ(m->recovery_violations, 0);
        CHECK_EQ(m->contention, 0);
        CHECK_EQ(m->sclk_violations, 0);
    }
}

static void test_boot_initialises_every_sensor(void)
{
    boot(MP_N_SENSORS);
    take();
    for (int i = 0; i < MP_N_SENSORS; i++) {
        CHECK_EQ(frame[i].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
        CHECK_EQ(s.sensor[i].product_id1, 0x30);
        CHECK_EQ(s.sensor[i].product_id2, 0x70);
        CHECK_EQ(fake_bus_model.s[i].operation_mode, FCT3065_OPERATION_MODE_INIT);
        CHECK_EQ(fake_bus_model.s[i].configuration, 1); /* 1000 CPI */
        CHECK_EQ(fake_bus_model.s[i].write_protect, FCT3065_WRITE_PROTECT_LOCK);
        CHECK_EQ(s.sensor[i].reinits, 0);
    }
    check_bus_clean();
}

static void test_accepts_both_product_id1_variants(void)
{
    fake_bus_reset(MP_N_SENSORS, 0);
    for (int i = 0; i < MP_N_SENSORS; i++) {
        fake_bus_model.s[i].product_id1 = (i % 2) ? 0x31 : 0x30; /* both seen on FCT3065s */
        fake_bus_model.s[i].product_id2 = (i % 2) ? 0x00 : 0x70;
        fct3065_model_plug(&fake_bus_model, i, true, 0);
    }
    tick_no = 0;
    sampler_init(&s, 1000, false);
    for (int i = 0; i < BOOT_TICKS_MAX && !sampler_booted(&s); i++) tick();
    sampler_take_frame(&s, frame);
    tick();
    take();
    for (int i = 0; i < MP_N_SENSORS; i++) {
        CHECK_EQ(frame[i].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
        CHECK_EQ(s.sensor[i].product_id1, (i % 2) ? 0x31 : 0x30);
        CHECK_EQ(s.sensor[i].product_id2, (i % 2) ? 0x00 : 0x70);
    }
}

static void test_accumulates_every_delta_into_cumulative_counts(void)
{
    boot(MP_N_SENSORS);
    int32_t want_x[MP_N_SENSORS] = {0}, want_y[MP_N_SENSORS] = {0};
    for (int k = 0; k < 500; k++) {
        for (int i = 0; i < MP_N_SENSORS; i++) {
            int32_t dx = (k * 7 + i * 13) % 91 - 45, dy = 30 - (k * 5 + i) % 61;
            fct3065_model_move(&fake_bus_model, i, dx, dy);
            want_x[i] += dx;
            want_y[i] += dy;
        }
        tick();
    }
    take();
    for (int i = 0; i < MP_N_SENSORS; i++) {
        CHECK_EQ(frame[i].x_counts, want_x[i]);
        CHECK_EQ(frame[i].y_counts, want_y[i]);
        CHECK(frame[i].status & MP_ST_MOTION, "sensor %d: MOTION not reported", i);
        CHECK(frame[i].status & MP_ST_OK, "sensor %d: not OK", i);
        CHECK(frame[i].status & MP_ST_QFRESH, "sensor %d: quality never read", i);
        CHECK_EQ(frame[i].quality, 0x40);
    }
    check_bus_clean();
}

static void test_overflow_still_adds_the_saturated_delta(void)
{
    boot(MP_N_SENSORS);
    take();
    fct3065_model_move(&fake_bus_model, 0, 300, -500);
    tick();
    take();
    CHECK_EQ(frame[0].x_counts, 127);
    CHECK_EQ(frame[0].y_counts, -128);
    CHECK_EQ(frame[0].status & (MP_ST_DXOVF | MP_ST_DYOVF | MP_ST_OK | MP_ST_MOTION),
             MP_ST_DXOVF | MP_ST_DYOVF | MP_ST_OK | MP_ST_MOTION);
    fct3065_model_move(&fake_bus_model, 0, 5, 5);
    tick();
    take();
    CHECK_EQ(frame[0].x_counts, 132);
    CHECK_EQ(frame[0].y_counts, -123);
    CHECK_EQ(frame[0].status & (MP_ST_DXOVF | MP_ST_DYOVF), 0);
    check_bus_clean();
}

static void test_status_flags_cover_the_whole_frame_interval(void)
{
    boot(MP_N_SENSORS);
    take();
    fct3065_model_move(&fake_bus_model, 0, 1, 0);
    ticks(4); /* motion in the first of 4 ticks */
    take();
    CHECK(frame[0].status & MP_ST_MOTION, "MOTION lost within the interval");
    ticks(4);
    take();
    CHECK_EQ(frame[0].status & MP_ST_MOTION, 0);
    CHECK_EQ(frame[0].x_counts, 1);
}

static void test_missing_sensor_at_boot_never_blocks_the_others(void)
{
    if (MP_N_SENSORS < 2) return;
    boot(MP_N_SENSORS - 1); /* the last one is not plugged */
    int last = MP_N_SENSORS - 1;
    uint32_t resyncs0 = s.resyncs;
    for (int k = 0; k < 2000; k++) {
        fct3065_model_move(&fake_bus_model, 0, 1, -1);
        tick();
    }
    take();
    CHECK_EQ(frame[0].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
    CHECK_EQ(frame[0].x_counts, 2000);
    CHECK_EQ(frame[0].y_counts, -2000);
    CHECK_EQ(frame[last].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_FAULT);
    CHECK_EQ(s.sensor[last].product_id1, 0xFF); /* what its probes read: all ones (S6.2) */
    CHECK(s.sensor[last].read_errors >= 2000, "read_errors %u",
          (unsigned)s.sensor[last].read_errors);
    /* An all-ones line is left alone: no resync, no tick skipped for the others (the silent
     * fallback comes MP_RESYNC_SILENT_MS after boot, beyond this run). */
    CHECK_EQ(s.resyncs - resyncs0, 0);
    CHECK_EQ(s.ticks_skipped, 0);
    check_bus_clean();
}

static void test_no_sensor_at_all_still_boots_and_ticks(void)
{
    boot(0);
    ticks(100);
    take();
    for (int i = 0; i < MP_N_SENSORS; i++) {
        CHECK_EQ(frame[i].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_FAULT);
    }
}

/* Unplug sensor v after 50 ticks of motion; returns its held x count once it is FAULT (within
 * 100 ms, spec S6.1.8), checking the counts and the quality are held meanwhile. */
static int32_t unplug_last(int v)
{
    boot(MP_N_SENSORS);
    for (int k = 0; k < 50; k++) {
        for (int i = 0; i < MP_N_SENSORS; i++) fct3065_model_move(&fake_bus_model, i, 2, 1);
        tick();
    }
    take();
    int32_t held_x = frame[v].x_counts;
    uint8_t quality = frame[v].quality;
    CHECK_EQ(held_x, 100);
    fct3065_model_plug(&fake_bus_model, v, false, fake_bus_now_ns);
    int faulted_after = -1;
    for (int k = 0; k < 100 && faulted_after < 0; k++) {
        tick();
        take();
        if (frame[v].status & MP_ST_FAULT) faulted_after = k + 1;
        CHECK_EQ(frame[v].x_counts, held_x);
    }
    CHECK(faulted_after > 0 && faulted_after <= 3, "FAULT after %d ticks", faulted_after);
    ticks(200);
    take();
    CHECK_EQ(frame[v].quality, quality); /* held, not the floating line's 0xFF */
    CHECK_EQ(frame[v].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_FAULT);
    return held_x;
}

typedef struct {
    int ok_after;      /* ticks from the plug to the first OK frame of sensor v */
    int reinit_seen;   /* frames with REINIT */
    int skipped_seen;  /* frames with SKIPPED */
    uint32_t resyncs, ticks_skipped;
} replug_t;

/* Re-plug sensor v `offset_ns` into the next tick and run `k_max` ticks moving every sensor
 * by (1, 0) per tick: the others read on every tick but the skipped ones, never losing
 * motion, and v's counts go on from the held value. */
static replug_t replug_last(int v, int32_t held_x, uint64_t offset_ns, int k_max)
{
    replug_t r = {.ok_after = -1};
    uint32_t resyncs0 = s.resyncs, skipped0 = s.ticks_skipped;
    int32_t others_x = s.sensor[0].frame.x_counts;
    fake_bus_schedule_plug(v, 1, tick_no * TICK_NS + offset_ns);
    for (int k = 0; k < k_max; k++) {
        for (int i = 0; i < MP_N_SENSORS; i++) fct3065_model_move(&fake_bus_model, i, 1, 0);
        uint32_t latches0 = fake_bus_model.s[0].motion_latches;
        uint32_t skipped_before = s.ticks_skipped;
        tick();
        take();
        if (v != 0) {
            others_x += 1;
            /* read on every tick but a skipped one, whose motion the next read brings in */
            CHECK_EQ(fake_bus_model.s[0].motion_latches - latches0,
                     s.ticks_skipped == skipped_before ? 1 : 0);
            if (s.ticks_skipped == skipped_before) CHECK_EQ(frame[0].x_counts, others_x);
            CHECK_EQ(frame[0].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
        }
        if (frame[v].status & MP_ST_REINIT) r.reinit_seen++;
        if (frame[0].status & MP_ST_SKIPPED) r.skipped_seen++;
        if (r.ok_after < 0 && (frame[v].status & MP_ST_OK)) {
            r.ok_after = k;
            CHECK_EQ(frame[v].x_counts, held_x); /* no jump: motion before the OK is not counted */
        }
        if (r.ok_after < 0) CHECK_EQ(frame[v].x_counts, held_x);
    }
    if (r.ok_after >= 0) {
        CHECK_EQ(frame[v].x_counts, held_x + (k_max - 1 - r.ok_after));
        CHECK_EQ(fake_bus_model.s[v].operation_mode, FCT3065_OPERATION_MODE_INIT);
    }
    r.resyncs = s.resyncs - resyncs0;
    r.ticks_skipped = s.ticks_skipped - skipped0;
    check_bus_clean();
    return r;
}

/* A chip re-plugged between bursts is in step: it answers its ID at the next probe and is OK
 * after ID2 and the four init writes, well within 20 ms, without a resync or a skipped tick. */
static void test_replug_in_step_is_back_in_milliseconds_without_a_resync(void)
{
    int v = MP_N_SENSORS - 1;
    int32_t held_x = unplug_last(v);
    replug_t r = replug_last(v, held_x, 500000u, 100);
    CHECK(r.ok_after >= 0 && r.ok_after <= 10, "OK after %d ticks", r.ok_after);
    CHECK_EQ(r.reinit_seen, 1);
    CHECK_EQ(s.sensor[v].reinits, 1);
    CHECK_EQ(r.resyncs, 0);
    CHECK_EQ(r.ticks_skipped, 0);
    CHECK_EQ(r.skipped_seen, 0);
}

/* Plugged 2 us into a tick (inside the first transfer) the chip comes up out of step and
 * answers garbage: one resync after that tick's last transfer, one skipped tick, flagged. */
static void test_replug_out_of_step_costs_one_flagged_skipped_tick(void)
{
    int v = MP_N_SENSORS - 1;
    int32_t held_x = unplug_last(v);
    replug_t r = replug_last(v, held_x, 2000u, 100);
    CHECK(r.ok_after >= 0 && r.ok_after <= 20 + SAMPLER_RESYNC_SKIPPED_TICKS,
          "OK after %d ticks", r.ok_after);
    CHECK_EQ(r.resyncs, 1);
    CHECK_EQ(r.ticks_skipped, SAMPLER_RESYNC_SKIPPED_TICKS);
    CHECK_EQ(r.skipped_seen, SAMPLER_RESYNC_SKIPPED_TICKS);
    CHECK_EQ(r.reinit_seen, 1);
#if MP_RESYNC_TIMING == FCT3065_RESYNC_LONG /* the vendor SDK's timing, as the chips saw it */
    CHECK(fake_bus_sclk_low_max_ns >= 10000000u, "SCLK low %llu ns",
          (unsigned long long)fake_bus_sclk_low_max_ns);
    CHECK(fake_bus_high_after_long_low_min_ns >= 40000000u, "SCLK high %llu ns",
          (unsigned long long)fake_bus_high_after_long_low_min_ns);
#else
    CHECK(fake_bus_sclk_low_max_ns < 1000000u, "SCLK low %llu ns",
          (unsigned long long)fake_bus_sclk_low_max_ns);
#endif
}

/* Plugged 40 us into a tick the model's chip comes up out of step and silent (all ones, like
 * an empty socket): only the slow fallback resync (MP_RESYNC_SILENT_MS) brings it back. */
static void test_replug_out_of_step_and_silent_is_back_after_the_fallback(void)
{
    int v = MP_N_SENSORS - 1;
    int32_t held_x = unplug_last(v);
    int k_max = (int)(MP_RESYNC_SILENT_MS * MP_TICK_HZ / 1000u) + 50;
    replug_t r = replug_last(v, held_x, 40000u, k_max);
    CHECK(r.ok_after >= 0, "never came back");
    CHECK_EQ(r.resyncs, 1);
    CHECK_EQ(r.ticks_skipped, SAMPLER_RESYNC_SKIPPED_TICKS);
    CHECK_EQ(r.reinit_seen, 1);
}

/* A line stuck low answers 0x00: garbage, but a resync does not heal it. Resyncs back off
 * (at once, then 16 ms doubling to 1024 ms): 8 skipped ticks in 3 s, one per second after
 * (the long resync: at once, then 1 s doubling to 8 s, 50 skipped ticks each). */
static void test_stuck_low_line_is_resynced_with_backoff(void)
{
    boot(MP_N_SENSORS);
    int v = MP_N_SENSORS - 1;
    fake_bus_model.s[v].product_id1 = 0x00;
    uint32_t resyncs0 = s.resyncs;
    ticks(3000);
#if MP_RESYNC_TIMING == 0 /* at once, then 16 ms doubling to 1024 ms */
    CHECK(s.resyncs - resyncs0 >= 7 && s.resyncs - resyncs0 <= 9, "resyncs %u",
          (unsigned)(s.resyncs - resyncs0));
#else /* at once, then 1024 ms doubling to 8192 ms */
    CHECK(s.resyncs - resyncs0 >= 2 && s.resyncs - resyncs0 <= 3, "resyncs %u",
          (unsigned)(s.resyncs - resyncs0));
#endif
    CHECK_EQ(s.ticks_skipped, (s.resyncs - resyncs0) * SAMPLER_RESYNC_SKIPPED_TICKS);
    uint32_t before = s.resyncs;
    ticks(MP_RESYNC_TIMING == 0 ? 3000 : 9000);
    CHECK(s.resyncs - before >= 1 && s.resyncs - before <= 3, "resyncs %u",
          (unsigned)(s.resyncs - before));
    take();
    CHECK_EQ(frame[v].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_FAULT);
    if (v != 0) CHECK_EQ(frame[0].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
}

static void test_dead_sensor_reading_zeros_is_flagged(void)
{
    boot(MP_N_SENSORS);
    fake_bus_model.s[0].product_id1 = 0x00; /* answers, but all zeros: product ID mismatch */
    int faulted_after = -1;
    for (int k = 0; k < 100 && faulted_after < 0; k++) {
        tick();
        take();
        if (frame[0].status & MP_ST_FAULT) faulted_after = k + 1;
    }
    CHECK(faulted_after > 0 && faulted_after <= 3, "FAULT after %d ticks", faulted_after);
    CHECK_EQ(frame[0].status & MP_ST_OK, 0);
    CHECK_EQ(s.sensor[0].product_id1, 0x00); /* INFO says what it answers (S6.2, 1.3) */
}

static void test_info_keeps_the_answer_of_a_chip_of_another_kind(void)
{
    boot(MP_N_SENSORS);
    int k = MP_N_SENSORS - 1;
    fake_bus_model.s[k].product_id1 = 0x12; /* not a PAW3204-family ID */
    ticks(20);
    take();
    CHECK_EQ(frame[k].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_FAULT);
    CHECK_EQ(s.sensor[k].product_id1, 0x12);
    fake_bus_model.s[k].product_id1 = 0x31; /* the right chip again: OK 6 ticks after its
                                               * next probe (the long resync holds 50 ticks) */
    ticks(MP_RESYNC_TIMING == 0 ? 10 : 100);
    take(); /* an interval that began FAULT */
    ticks(2);
    take();
    CHECK_EQ(frame[k].status & (MP_ST_OK | MP_ST_FAULT), MP_ST_OK);
    CHECK_EQ(s.sensor[k].product_id1, 0x31);
}

/* Spec S6.1.8 (1.4, review 4's Q2): a returning sensor is OK within 20 ticks that *read the
 * bus*; another line's resync on the shared clock holds it too. Sensor a answers its ID in
 * the same probe tick in which sensor g answers garbage: g's resync takes the next slot, its
 * held ticks follow, then a's PRODUCT_ID2 and four init writes: 7 reading ticks from the
 * probe tick, 7 + resync_skip_ticks tick periods (57 with the long resync). */
static void test_return_behind_another_lines_resync_counts_reading_ticks(void)
{
    if (MP_N_SENSORS < 2) return;
    int a = MP_N_SENSORS - 1, g = 0;
    boot(MP_N_SENSORS);
    fct3065_model_plug(&fake_bus_model, a, false, fake_bus_now_ns);
    ticks(20);
    CHECK(!(s.ok_mask & (1u << a)), "sensor %d still OK", a);
    while (s.check_quality != 1) tick(); /* the next alternation tick reads PRODUCT_ID1 */
    fake_bus_schedule_plug(a, 1, (tick_no - 1) * TICK_NS + 600000u); /* in step */
    fake_bus_model.s[g].product_id1 = 0x12;
    uint32_t resyncs0 = s.resyncs, skipped0 = s.ticks_skipped;
    int periods = 0;
    while (!(s.ok_mask & (1u << a)) && periods < 200) {
        tick();
        periods++;
    }
    int reading = periods - (int)(s.ticks_skipped - skipped0);
    CHECK_EQ(s.resyncs - resyncs0, 1);
    CHECK_EQ(reading, 7);
    CHECK_EQ(periods, 7 + SAMPLER_RESYNC_SKIPPED_TICKS);
    CHECK(reading <= 20, "back after %d reading ticks", reading);
    CHECK_EQ(s.sensor[a].reinits, 1);
    check_bus_clean();
}

/* Spec S6.1.8 (1.4, review 4's Q3): a host that keeps a SET_CPI waiting behind the one in
 * progress has the next applied right after each CONFIGURATION write (app.c), so writes would
 * hold every maintenance slot; PRODUCT_ID1 is still read in one of every 7 slots, and a sensor
 * that starts answering a wrong ID is not OK within 7 ticks (the bound: 8). */
static void test_set_cpi_after_set_cpi_cannot_starve_the_id_check(void)
{
    static const uint16_t cpis[] = {800, 1600};
    boot(MP_N_SENSORS);
    int g = MP_N_SENSORS - 1, k = 0;
    for (int t = 0; t < 40; t++) {
        if (sampler_cpi_written(&s)) sampler_set_cpi(&s, cpis[k++ % 2]);
        tick();
    }
    CHECK(s.ok_mask & (1u << g), "sensor %d not OK", g);
    int worst = 0;
    for (int round = 0; round < 7; round++) { /* the wrong ID from each phase of the slots */
        fake_bus_model.s[g].product_id1 = 0x12;
        int after = 0;
        while ((s.ok_mask & (1u << g)) && after < 100) {
            if (sampler_cpi_written(&s)) sampler_set_cpi(&s, cpis[k++ % 2]);
            tick();
            after++;
        }
        CHECK(after <= 7, "still OK %d ticks after answering a wrong ID", after);
        worst = after > worst ? after : worst;
        fake_bus_model.s[g].product_id1 = 0x30; /* back: PRODUCT_ID2 and its init writes */
        for (int t = 0; t < 20 + round + SAMPLER_RESYNC_SKIPPED_TICKS; t++) {
            if (sampler_cpi_written(&s)) sampler_set_cpi(&s, cpis[k++ % 2]);
            tick();
        }
        CHECK(s.ok_mask & (1u << g), "sensor %d not back", g);
    }
    CHECK(k > 40, "only %d SET_CPIs applied", k);
    CHECK(worst >= 2, "worst %d", worst);
    check_bus_clean();
}

/* Spec S12.3 (1.4, review 4's Q9): a sensor that goes away during its own re-initialisation
 * (after its probe answered a valid ID) is not judged while it is initialised: the init ends,
 * the sensor is OK (REINIT, counted in reinits) and the next tick's all-ones reads find it
 * gone, like any OK sensor's; the writes, which reach every chip, end with the lock. */
static void test_sensor_gone_during_its_init_ends_the_init_then_faults(void)
{
    int a = MP_N_SENSORS - 1;
    boot(MP_N_SENSORS);
    fct3065_model_plug(&fake_bus_model, a, false, fake_bus_now_ns);
    ticks(20);
    fake_bus_schedule_plug(a, 1, (tick_no - 1) * TICK_NS + 600000u); /* in step */
    int k = 0;
    while (!(s.config_mask & (1u << a)) && k++ < 100) tick(); /* its probe read the ID */
    CHECK(s.config_mask & (1u << a), "sensor %d never answered", a);
    fct3065_model_plug(&fake_bus_model, a, false, fake_bus_now_ns); /* gone again */
    take();
    int init = 0;
    while (!(s.ok_mask & (1u << a)) && init < 20) {
        tick();
        init++;
    }
    CHECK_EQ(init, 5); /* PRODUCT_ID2 (read as 0xFF: reported as read) and four writes */
    CHECK_EQ(s.sensor[a].product_id2, 0xFF);
    CHECK_EQ(s.sensor[a].reinits, 1);
    tick(); /* its MOTION_STATUS and deltas read all ones: not OK at the end of this tick */
    CHECK(!(s.ok_mask & (1u << a)), "sensor %d still OK", a);
    take();
    CHECK_EQ(frame[a].status & (MP_ST_OK | MP_ST_FAULT | MP_ST_REINIT), MP_ST_FAULT | MP_ST_REINIT);
    ticks(4);
    CHECK_EQ(s.sensor[a].product_id1, 0xFF); /* its next probe read the pull-up */
    for (int i = 0; i < MP_N_SENSORS; i++) {
        if (i != a) CHECK_EQ(fake_bus_model.s[i].write_protect, FCT3065_WRITE_PROTECT_LOCK);
    }
    check_bus_clean();
}

static void test_set_cpi_reaches_every_chip_through_write_protect(void)
{
    boot(MP_N_SENSORS);
    CHECK(!sampler_set_cpi(&s, 1200), "1200 CPI accepted");
    CHECK(sampler_set_cpi(&s, 1600), "1600 CPI rejected");
    ticks(4); /* unlock, CONFIGURATION, lock; right after the boot init's writes the
               * PRODUCT_ID1 check that is due (S6.1.8: one in 7 slots) comes first */
    for (int i = 0; i < MP_N_SENSORS; i++) {
        CHECK_EQ(fake_bus_model.s[i].configuration, 3);
        CHECK_EQ(fake_bus_model.s[i].write_protect, FCT3065_WRITE_PROTECT_LOCK);
    }
    CHECK_EQ(sampler_cpi(&s), 1600);
    check_bus_clean();
}

/* Lock-step: every sensor latches MOTION_STATUS at the same instant, and every tick clocks
 * the same number of edges (flat budget: 4 transfers of 16 bits). */
static void test_all_sensors_latch_on_the_same_edge_with_flat_bus_time(void)
{
    boot(MP_N_SENSORS);
    ticks(10);
    for (int k = 0; k < 20; k++) {
        uint32_t e0 = fake_bus_sclk_edges;
        tick();
        CHECK_EQ(fake_bus_sclk_edges - e0, 4 * 16 * 2);
        for (int i = 1; i < MP_N_SENSORS; i++) {
            CHECK_EQ(fake_bus_model.s[i].motion_latch_ns, fake_bus_model.s[0].motion_latch_ns);
        }
    }
}

static const check_case_t cases[] = {
    {"boot_initialises_every_sensor", test_boot_initialises_every_sensor},
    {"accepts_both_product_id1_variants", test_accepts_both_product_id1_variants},
    {"info_keeps_the_answer_of_a_chip_of_another_kind",
     test_info_keeps_the_answer_of_a_chip_of_another_kind},
    {"accumulates_every_delta_into_cumulative_counts",
     test_accumulates_every_delta_into_cumulative_counts},
    {"overflow_still_adds_the_saturated_delta", test_overflow_still_adds_the_saturated_delta},
    {"status_flags_cover_the_whole_frame_interval",
     test_status_flags_cover_the_whole_frame_interval},
    {"missing_sensor_at_boot_never_blocks_the_others",
     test_missing_sensor_at_boot_never_blocks_the_others},
    {"no_sensor_at_all_still_boots_and_ticks", test_no_sensor_at_all_still_boots_and_ticks},
    {"replug_in_step_is_back_in_milliseconds_without_a_resync",
     test_replug_in_step_is_back_in_milliseconds_without_a_resync},
    {"replug_out_of_step_costs_one_flagged_skipped_tick",
     test_replug_out_of_step_costs_one_flagged_skipped_tick},
    {"replug_out_of_step_and_silent_is_back_after_the_fallback",
     test_replug_out_of_step_and_silent_is_back_after_the_fallback},
    {"stuck_low_line_is_resynced_with_backoff", test_stuck_low_line_is_resynced_with_backoff},
    {"dead_sensor_reading_zeros_is_flagged", test_dead_sensor_reading_zeros_is_flagged},
    {"return_behind_another_lines_resync_counts_reading_ticks",
     test_return_behind_another_lines_resync_counts_reading_ticks},
    {"set_cpi_after_set_cpi_cannot_starve_the_id_check",
     test_set_cpi_after_set_cpi_cannot_starve_the_id_check},
    {"sensor_gone_during_its_init_ends_the_init_then_faults",
     test_sensor_gone_during_its_init_ends_the_init_then_faults},
    {"set_cpi_reaches_every_chip_through_write_protect",
     test_set_cpi_reaches_every_chip_through_write_protect},
    {"all_sensors_latch_on_the_same_edge_with_flat_bus_time",
     test_all_sensors_latch_on_the_same_edge_with_flat_bus_time},
    {0, 0},
};

int main(int argc, char **argv) { return check_main(cases, argc, argv); }
