/*
 * The application layer (app.c: SAMPLE/INFO/HEALTH production, the tick -> main-loop
 * snapshot handover, commands) compiled for the host with the real sampler, driver, link and
 * framing, behind the fake sensor bus. Driven from stdin by tests/test_firmware_app.py, which
 * decodes what comes out with the host decoder:
 *
 *   tick K      run K ticks (1 ms apart) without the main loop
 *   poll        one main-loop pass (frame and queue what the ticks left)
 *   cycle K     K times: tick, poll
 *   line B      the UART sends B bytes per tick (default 100: 1 Mbaud; 0 stalls the line)
 *   rx HEX      bytes into the command receiver
 *   unplug I / plug I
 *   config I    -> the CONFIGURATION register of sensor I's model
 *   writes I    -> how many register writes sensor I's model has taken
 *   reset C     the MCU resets with reset_cause C (the chips stay powered and configured;
 *               the app's clock restarts: its first tick after this has t_us 1000)
 *   drain       -> everything the UART sent since the last drain plus what is still queued,
 *                  hex (empties the ring)
 *
 * Each request answers one line ("ok" unless it prints something).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "fake_bus.h"

static uint64_t tick_no;
static uint64_t epoch; /* tick_no at the last MCU reset */
static long line_bytes_per_tick = 100;
static uint8_t sent[1 << 20];
static size_t sent_len;

static void kick(void) {}

/* The UART drains the ring at the line rate, between ticks. */
static void uart_send(long bytes)
{
    int16_t b;
    while (bytes-- > 0 && sent_len < sizeof sent && (b = mp_link_pop(&app_tx_link)) >= 0) {
        sent[sent_len++] = (uint8_t)b;
    }
}

static void tick(void)
{
    tick_no++;
    fake_bus_advance_to(tick_no * 1000000ull);
    app_tick((uint32_t)((tick_no - epoch) * 1000u), 0);
    uart_send(line_bytes_per_tick);
}

/* "latepoll N": N passes of the main loop, each with one tick coming in it right after it
 * read cpi_done (MP_INTERRUPT_POINT), the AVR's race of a main loop a tick late */
static int late_mode;
void mp_test_interrupt_point(void)
{
    if (late_mode) {
        late_mode = 0;
        tick();
    }
}

int main(void)
{
    static char line[8192];
    fake_bus_reset(MP_N_SENSORS, MP_N_SENSORS);
    app_init(0x01, kick);
    while (fgets(line, sizeof line, stdin)) {
        char *cmd = strtok(line, " \t\r\n");
        char *arg = strtok(NULL, " \t\r\n");
        if (!cmd) continue;
        if (!strcmp(cmd, "tick")) {
            for (long k = atol(arg); k > 0; k--) tick();
        } else if (!strcmp(cmd, "poll")) {
            if (app_pending()) app_poll();
        } else if (!strcmp(cmd, "cycle")) {
            for (long k = atol(arg); k > 0; k--) {
                tick();
                if (app_pending()) app_poll();
            }
        } else if (!strcmp(cmd, "latepoll")) {
            for (long k = atol(arg); k > 0; k--) {
                late_mode = 1;
                app_poll();
                late_mode = 0;
            }
        } else if (!strcmp(cmd, "line")) {
            line_bytes_per_tick = atol(arg);
        } else if (!strcmp(cmd, "rx")) {
            for (size_t i = 0; arg && arg[2 * i] && arg[2 * i + 1]; i++) {
                unsigned v;
                sscanf(arg + 2 * i, "%2x", &v);
                app_rx_byte((uint8_t)v);
            }
        } else if (!strcmp(cmd, "unplug") || !strcmp(cmd, "plug")) {
            fct3065_model_plug(&fake_bus_model, atoi(arg), cmd[0] == 'p', fake_bus_now_ns);
        } else if (!strcmp(cmd, "id1")) { /* id1 I V: sensor I's chip answers PRODUCT_ID1 V */
            char *v = strtok(NULL, " \t\r\n");
            fake_bus_model.s[atoi(arg)].product_id1 = (uint8_t)strtol(v ? v : "0", NULL, 0);
        } else if (!strcmp(cmd, "config")) {
            printf("%u\n", fake_bus_model.s[atoi(arg)].configuration);
            fflush(stdout);
            continue;
        } else if (!strcmp(cmd, "writes")) {
            printf("%lu\n", (unsigned long)fake_bus_model.s[atoi(arg)].writes);
            fflush(stdout);
            continue;
        } else if (!strcmp(cmd, "reset")) {
            epoch = tick_no;
            app_init((uint8_t)strtol(arg ? arg : "0", NULL, 0), kick);
        } else if (!strcmp(cmd, "drain")) {
            uart_send(1 << 20);
            for (size_t i = 0; i < sent_len; i++) printf("%02x", sent[i]);
            sent_len = 0;
            printf("\n");
            fflush(stdout);
            continue;
        } else {
            fprintf(stderr, "unknown request %s\n", cmd);
            return 2;
        }
        printf("ok\n");
        fflush(stdout);
    }
    return 0;
}
