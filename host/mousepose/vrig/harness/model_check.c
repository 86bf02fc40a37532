/*
 * Drives the FCT3065 model (fct3065_model.c, the virtual rig's emulated chip) directly with
 * host accesses of chosen timing, to prove that a host breaking the datasheet timing is
 * caught:
 *
 *   model_check HALF_NS HOLD_NS GAP_AFTER_WRITE_NS
 *
 * Does one read of PRODUCT_ID1 with HOLD_NS between the address and the first data clock,
 * one write of OPERATION_MODE, then, GAP_AFTER_WRITE_NS later, a read of OPERATION_MODE; SCLK
 * half periods are HALF_NS. Prints `key value` lines: the bytes read and the violation
 * counters of the model (SCLK half periods under 50 ns, 10 MHz, count as violations).
 */
#include <stdio.h>
#include <stdlib.h>

#include "fct3065_model.h"

static fct3065_model_t m;
static uint64_t t_ns = 10000000; /* 10 ms after power-up: the port is idle and in step */
static uint64_t half_ns;
static uint8_t host_ddr, host_port = 0xFFu; /* SDIO as the host leaves it between edges */

/* As the firmware does: SCLK low first, then change SDIO; the chip samples on the rise. */
static void clock_out(uint8_t byte)
{
    for (int b = 7; b >= 0; b--) {
        t_ns += half_ns;
        fct3065_model_sclk(&m, false, host_ddr, host_port, t_ns);
        host_ddr = 0xFFu;
        host_port = ((byte >> b) & 1u) ? 0xFFu : 0x00u;
        t_ns += half_ns;
        fct3065_model_sclk(&m, true, host_ddr, host_port, t_ns);
    }
    host_ddr = 0x00u; /* released; pull-up */
    host_port = 0xFFu;
}

static uint8_t read_reg(uint8_t reg, uint64_t hold_ns)
{
    clock_out(reg & 0x7Fu);
    t_ns += hold_ns; /* host released SDIO; the chip needs tHOLD before data */
    uint8_t v = 0;
    for (int b = 0; b < 8; b++) {
        t_ns += half_ns;
        fct3065_model_sclk(&m, false, host_ddr, host_port, t_ns);
        t_ns += half_ns;
        fct3065_model_sclk(&m, true, host_ddr, host_port, t_ns);
        v = (uint8_t)((v << 1) | (fct3065_model_sdio(&m, host_ddr, host_port) & 1u));
    }
    return v;
}

static void write_reg(uint8_t reg, uint8_t value)
{
    clock_out(reg | 0x80u);
    clock_out(value);
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s HALF_NS HOLD_NS GAP_AFTER_WRITE_NS\n", argv[0]);
        return 2;
    }
    half_ns = strtoull(argv[1], NULL, 0);
    uint64_t hold = strtoull(argv[2], NULL, 0), gap = strtoull(argv[3], NULL, 0);
    fct3065_model_init(&m, 1, true);
    fct3065_model_plug(&m, 0, true, 0);
    uint8_t id1 = read_reg(0x00, hold);
    t_ns += 200000;
    write_reg(0x05, 0xA0);
    t_ns += gap;
    uint8_t mode = read_reg(0x05, 5000);
    const fct3065_model_sensor_t *s = &m.s[0];
    printf("product_id1 %u\noperation_mode %u\nthold_violations %u\nrecovery_violations %u\n"
           "contention %u\nsclk_violations %u\n", id1, mode, s->thold_violations,
           s->recovery_violations, s->contention, s->sclk_violations);
    return 0;
}
