/* See sim_rig.h. */
#include "sim_rig.h"

#include <stdlib.h>
#include <string.h>

#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_interrupts.h>
#include <simavr/sim_irq.h>
#include <simavr/sim_regbit.h>
#include <simavr/sim_time.h>

#include "mousepose_config.h"

#define STR_(x) #x
#define STR(x) STR_(x)
#define SDIO_PORT (STR(MP_SDIO_PORT_ID)[0])
#define SCLK_PORT (STR(MP_SCLK_PORT_ID)[0])
#if MP_WIRING == 2
#define SCLKS_PORT (STR(MP_SCLKS_PORT_ID)[0]) /* sensor i's own SCLK on bit MP_SCLKS_SHIFT + i */
#endif
#define BUSY_PORT (STR(MP_BUSY_PORT_ID)[0])
#define FRAME_PORT (STR(MP_FRAME_PROBE_PORT_ID)[0])
#define MOTION_EDGES (3u * 16u * 2u) /* MOTION_STATUS, DELTA_X, DELTA_Y: 16 bits, 2 edges */

static uint64_t cycle_ns(const sim_rig_t *rig)
{
    return rig->avr->cycle * 1000000000ull / rig->f_cpu;
}

static void sdio_state(sim_rig_t *rig, uint8_t *ddr, uint8_t *port)
{
    avr_ioport_state_t st;
    avr_ioctl(rig->avr, AVR_IOCTL_IOPORT_GETSTATE(SDIO_PORT), &st);
    *ddr = (uint8_t)st.ddr;
    *port = (uint8_t)st.port;
}

static sim_rig_tick_t *current_tick(sim_rig_t *rig)
{
    return rig->nticks ? &rig->ticks[rig->nticks - 1] : NULL;
}

/* Pin callbacks act on real edges only: DDR writes re-raise a pin's old level. */
static bool edge(bool *state, uint32_t value)
{
    bool level = value != 0;
    if (level == *state) {
        return false;
    }
    *state = level;
    return true;
}

/* An edge on the SCLK lines of the sensors in `clocked` (all of them on the shared SCLK): it
 * goes to those sensors' models; the tick's edge count takes the lines that move in one cycle
 * (one port write) as one edge of the bus. */
static void sclk_edge(sim_rig_t *rig, uint8_t clocked, bool level)
{
    uint8_t ddr, port;
    sdio_state(rig, &ddr, &port);
    uint64_t t = cycle_ns(rig);
    uint32_t latches_before[FCT3065_MODEL_MAX];
    for (int i = 0; i < rig->sensors.n; i++) latches_before[i] = rig->sensors.s[i].motion_latches;
    fct3065_model_sclk_lines(&rig->sensors, clocked, level, ddr, port, t);
    for (int i = 0; i < rig->sensors.n; i++) {
        if (rig->sensors.s[i].motion_latches != latches_before[i]) {
            uint64_t at = rig->sensors.s[i].motion_latch_ns;
            if (rig->last_latch_ns[i] && at >= rig->gaps_from_ns) {
                uint64_t gap = at - rig->last_latch_ns[i];
                if (gap > rig->latch_gap_max_ns[i]) rig->latch_gap_max_ns[i] = gap;
                if (rig->gap_limit_ns && gap > rig->gap_limit_ns) rig->latch_gaps_over[i]++;
            }
            rig->last_latch_ns[i] = at;
            /* the deltas this read latched: what the firmware should add up */
            rig->reported_x[i] += (uint32_t)(int32_t)rig->sensors.s[i].delta_x;
            rig->reported_y[i] += (uint32_t)(int32_t)rig->sensors.s[i].delta_y;
            rig->latched_fed_x[i] = rig->fed_x[i];
            rig->latched_fed_y[i] = rig->fed_y[i];
        }
    }

    /* Drive the SDIO pins with what the sensors put out. */
    uint8_t driving = fct3065_model_driving(&rig->sensors);
    uint8_t lines = fct3065_model_sdio(&rig->sensors, ddr, port);
    for (int i = 0; i < rig->sensors.n; i++) {
        if (driving & (1u << i)) {
            avr_raise_irq(avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ(SDIO_PORT), i),
                          (lines >> i) & 1u);
        }
    }

    sim_rig_tick_t *tk = current_tick(rig);
    if (!tk || !rig->busy) {
        return;
    }
    if (tk->edges == 0) tk->first_edge = rig->avr->cycle;
    if (tk->edges > 0 && tk->last_edge == rig->avr->cycle && rig->sclk_lines_level == level) {
        /* another line of the same port write */
    } else {
        tk->edges++;
    }
    rig->sclk_lines_level = level;
    tk->last_edge = rig->avr->cycle;
    if (tk->edges == MOTION_EDGES) tk->motion_end = rig->avr->cycle;
    for (int i = 0; i < rig->sensors.n; i++) {
        if (rig->sensors.s[i].motion_latches != latches_before[i]) {
            uint64_t at = rig->sensors.s[i].motion_latch_ns;
            if (tk->latches == 0 || at < tk->latch_min_ns) tk->latch_min_ns = at;
            if (tk->latches == 0 || at > tk->latch_max_ns) tk->latch_max_ns = at;
            tk->latches++;
        }
    }
}

#if MP_WIRING != 2
/* The shared SCLK pin: every edge goes to every sensor model. */
static void on_sclk(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sim_rig_t *rig = param;
    if (edge(&rig->sclk, value)) {
        sclk_edge(rig, 0xFFu, rig->sclk);
    }
}
#else
/* One SCLK pin per sensor: each model listens to its own. */
static struct sclk_line {
    sim_rig_t *rig;
    uint8_t line;
    bool level;
} sclk_lines[FCT3065_MODEL_MAX];

static void on_sclk_line(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    struct sclk_line *l = param;
    if (edge(&l->level, value)) {
        sclk_edge(l->rig, (uint8_t)(1u << l->line), l->level);
    }
}
#endif

/* Busy probe: high for the work of one tick. */
static void on_busy(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sim_rig_t *rig = param;
    if (!edge(&rig->busy, value)) {
        return;
    }
    if (rig->busy) {
        if (rig->nticks < SIM_RIG_MAX_TICKS) {
            sim_rig_tick_t *tk = &rig->ticks[rig->nticks++];
            memset(tk, 0, sizeof *tk);
            tk->busy_start = rig->avr->cycle;
            tk->compare_cycle = rig->compare_cycle;
        }
        rig->tick_isr_ticks = rig->isr_ticks;
    } else {
        if (current_tick(rig)) {
            current_tick(rig)->busy_end = rig->avr->cycle;
        }
        if (rig->on_tick_end) {
            rig->on_tick_end(rig, rig->tick_ctx);
        }
    }
}

/* The tick timer's vector: pending 1 when raised, 0 when the CPU takes it (its ISR runs). */
static void on_tick_isr(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sim_rig_t *rig = param;
    if (value) {
        rig->isr_pending = true;
        rig->compare_cycle = rig->avr->cycle;
    } else if (rig->isr_pending) {
        rig->isr_pending = false;
        rig->isr_ticks++;
        if (!rig->first_isr_cycle) {
            rig->first_isr_cycle = rig->avr->cycle;
        }
    }
}

/* Frame probe: high while the main loop frames and queues messages. */
static void on_framing(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sim_rig_t *rig = param;
    if (!edge(&rig->framing, value)) {
        return;
    }
    if (rig->framing) {
        rig->framing_since = rig->avr->cycle;
        return;
    }
    uint64_t d = rig->avr->cycle - rig->framing_since;
    if (rig->framing_n == 0 || d < rig->framing_min) rig->framing_min = d;
    if (d > rig->framing_max) rig->framing_max = d;
    rig->framing_sum += d;
    rig->framing_n++;
}

static void on_uart_byte(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sim_rig_t *rig = param;

    if (rig->uart_len == rig->uart_cap) {
        rig->uart_cap = rig->uart_cap ? 2 * rig->uart_cap : 65536;
        rig->uart_out = realloc(rig->uart_out, rig->uart_cap);
    }
    rig->uart_out[rig->uart_len++] = (uint8_t)value;
}

/* The floor moves under every sensor once per millisecond. */
static avr_cycle_count_t on_motion(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr;
    sim_rig_t *rig = param;
    for (int i = 0; i < rig->sensors.n; i++) {
        sim_rig_move(rig, i, rig->move_dx[i], rig->move_dy[i]);
    }
    return when + rig->f_cpu / 1000u;
}

bool sim_rig_init(sim_rig_t *rig, const char *elf_path, int n_sensors)
{
    memset(rig, 0, sizeof *rig);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0) {
        fprintf(stderr, "sim_rig: cannot read %s\n", elf_path);
        return false;
    }
    if (!fw.mmcu[0]) {
        strcpy(fw.mmcu, MP_BOARD_MCU);
    } else if (strcmp(fw.mmcu, MP_BOARD_MCU) != 0) {
        fprintf(stderr, "sim_rig: %s is built for %s, this rig for %s\n", elf_path, fw.mmcu,
                MP_BOARD_MCU);
        return false;
    }
    if (!fw.frequency) {
        fw.frequency = 16000000u;
    }
    rig->avr = avr_make_mcu_by_name(fw.mmcu);
    if (!rig->avr) {
        fprintf(stderr, "sim_rig: simavr has no %s\n", fw.mmcu);
        return false;
    }
    avr_init(rig->avr);
    avr_load_firmware(rig->avr, &fw);
    rig->f_cpu = fw.frequency;
    rig->avr->frequency = fw.frequency;
    rig->sp_min = 0xFFFFu;

    fct3065_model_init(&rig->sensors, n_sensors, MP_SDIO_PULLUPS != 0);
    for (int i = 0; i < n_sensors; i++) {
        fct3065_model_plug(&rig->sensors, i, true, 0);
        rig->move_dx[i] = i + 1;
        rig->move_dy[i] = -(i + 1);
    }
    rig->sclk = true;
#if MP_WIRING == 2
    for (int i = 0; i < n_sensors; i++) {
        sclk_lines[i] = (struct sclk_line){rig, (uint8_t)i, true};
        avr_irq_register_notify(avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ(SCLKS_PORT),
                                              MP_SCLKS_SHIFT + i), on_sclk_line, &sclk_lines[i]);
    }
#else
    avr_irq_register_notify(avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ(SCLK_PORT),
                                          MP_SCLK_BIT), on_sclk, rig);
#endif
    avr_irq_register_notify(avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ(BUSY_PORT),
                                          MP_BUSY_BIT), on_busy, rig);
    avr_irq_register_notify(avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ(FRAME_PORT),
                                          MP_FRAME_PROBE_BIT), on_framing, rig);

    uint32_t flags = 0;
    avr_ioctl(rig->avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP); /* ~15x faster */
    avr_ioctl(rig->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    rig->uart_flags = flags;
    avr_irq_t *tick_irq = avr_get_interrupt_irq(rig->avr, SIM_RIG_TICK_VECTOR);
    if (tick_irq) {
        avr_irq_register_notify(tick_irq + AVR_INT_IRQ_PENDING, on_tick_isr, rig);
    }
    avr_irq_register_notify(avr_io_getirq(rig->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_byte, rig);
    for (avr_io_t *io = rig->avr->io_port; io; io = io->next) {
        if (!strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0') {
            rig->uart0 = (avr_uart_t *)io;
        }
    }
    avr_cycle_timer_register(rig->avr, rig->f_cpu / 1000u, on_motion, rig);
    return true;
}

void sim_rig_imu(sim_rig_t *rig, bool present, int kind)
{
    mpu6050_model_attach(&rig->imu, rig->avr, present, kind);
}

void sim_rig_plug(sim_rig_t *rig, int sensor, bool present)
{
    rig->last_latch_ns[sensor] = 0; /* its read intervals start again */
    fct3065_model_plug(&rig->sensors, sensor, present, cycle_ns(rig));
}

typedef struct pending_send {
    struct pending_send *next;
    uint64_t cycle;
    uint8_t bytes[256];
    size_t len, at;
} pending_send_t;

/* Sends wait in one list sorted by cycle, behind one cycle timer (simavr has few). */
static pending_send_t *send_queue;

/* One byte per byte time of the line (10 bits: start, 8 data, stop), as the MEGA's USB
 * bridge delivers them: raising them all at once would run the receive interrupt back to
 * back, which no real line does. */
static avr_cycle_count_t on_send(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    sim_rig_t *rig = param;
    pending_send_t *p = send_queue;
    if (!p) return 0;
    avr_irq_t *in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_raise_irq(in, p->bytes[p->at++]);
    avr_cycle_count_t next = when + (rig->rx_cycles_per_byte ? rig->rx_cycles_per_byte
                                                             : rig->f_cpu / (MP_BAUD / 10u));
    if (p->at < p->len) {
        return next;
    }
    send_queue = p->next;
    free(p);
    if (!send_queue) return 0;
    return send_queue->cycle > next ? send_queue->cycle : next;
}

void sim_rig_send_at(sim_rig_t *rig, uint64_t cycle, const uint8_t *bytes, size_t len)
{
    pending_send_t *p = calloc(1, sizeof *p);
    p->cycle = cycle;
    p->len = len < sizeof p->bytes ? len : sizeof p->bytes;
    memcpy(p->bytes, bytes, p->len);
    if (!p->len) {
        free(p);
        return;
    }
    pending_send_t **at = &send_queue;
    while (*at && (*at)->cycle <= cycle) at = &(*at)->next;
    p->next = *at;
    *at = p;
    if (send_queue == p && p->next == NULL) {
        avr_cycle_timer_register(rig->avr, cycle > rig->avr->cycle ? cycle - rig->avr->cycle : 1,
                                 on_send, rig);
    } else if (send_queue == p) {
        /* a new head before a started one: it waits behind it */
        p->cycle = p->next->cycle;
        send_queue = p->next;
        p->next = send_queue->next;
        send_queue->next = p;
    }
}

bool sim_rig_run(sim_rig_t *rig, uint64_t cycles)
{
    while (rig->avr->cycle < cycles) {
        uint32_t pc = rig->avr->pc;
        avr_cycle_count_t c0 = rig->avr->cycle;
        int state = avr_run(rig->avr);
        sim_rig_after_step(rig);
        uint16_t sp = (uint16_t)(rig->avr->data[R_SPL] | rig->avr->data[R_SPH] << 8);
        if (sp < rig->sp_min) rig->sp_min = sp;
        if (rig->prof && c0 >= rig->prof_from && pc / 2u < SIM_RIG_PROF_WORDS) {
            rig->prof[pc / 2u] += rig->avr->cycle - c0;
        }
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "sim_rig: CPU %s at cycle %llu\n",
                    state == cpu_Done ? "stopped" : "crashed",
                    (unsigned long long)rig->avr->cycle);
            return false;
        }
    }
    return true;
}

uint64_t sim_rig_cycle(const sim_rig_t *rig) { return rig->avr->cycle; }

void sim_rig_move(sim_rig_t *rig, int sensor, int32_t dx, int32_t dy)
{
    if (!rig->sensors.s[sensor].present) {
        return; /* nobody there to see the floor move */
    }
    fct3065_model_move(&rig->sensors, sensor, dx, dy);
    rig->fed_x[sensor] += (uint32_t)dx;
    rig->fed_y[sensor] += (uint32_t)dy;
}

void sim_rig_fix_uart(sim_rig_t *rig)
{
    avr_uart_t *u = rig->uart0;
    if (!u) return;
    static const int databits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
    uint32_t ubrr = avr_regbit_get(rig->avr, u->ubrrl) |
                    ((uint32_t)avr_regbit_get(rig->avr, u->ubrrh) << 8);
    uint64_t bit = (ubrr + 1u) * 8u * (avr_regbit_get(rig->avr, u->u2x) ? 1u : 2u);
    int db = databits[avr_regbit_get(rig->avr, u->ucsz) |
                      (avr_regbit_get(rig->avr, u->ucsz2) << 2)];
    u->cycles_per_byte = bit * (uint64_t)(1 + db + 1 + avr_regbit_get(rig->avr, u->usbs));
}

void sim_rig_reset(sim_rig_t *rig)
{
    avr_reset(rig->avr); /* clears the cycle timers: pending sends are lost */
    while (send_queue) {
        pending_send_t *p = send_queue;
        send_queue = p->next;
        free(p);
    }
    avr_regbit_set(rig->avr, rig->avr->reset_flags.extrf);
    uint32_t flags = rig->uart_flags;
    avr_ioctl(rig->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    rig->isr_ticks = 0;
    rig->tick_isr_ticks = 0;
    rig->isr_pending = false;
    rig->resets++;
}
