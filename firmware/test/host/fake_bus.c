/* See fake_bus.h. Every port access costs one AVR cycle (62.5 ns, rounded up). */
#include "fake_bus.h"

#include "bus_port.h"

#define ACCESS_NS 63u

fct3065_model_t fake_bus_model;
uint64_t fake_bus_now_ns;
uint32_t fake_bus_sclk_edges;
uint64_t fake_bus_sclk_low_max_ns, fake_bus_high_after_long_low_min_ns = UINT64_MAX;
static uint64_t last_edge_ns;
static int after_long_low;

static uint8_t host_ddr, host_port = 0xFFu;

static struct {
    int pending, sensor, present;
    uint64_t t_ns;
} plug_event;

void fake_bus_schedule_plug(int i, int present, uint64_t t_ns)
{
    plug_event.pending = 1;
    plug_event.sensor = i;
    plug_event.present = present;
    plug_event.t_ns = t_ns;
}

void fake_bus_reset(int n_sensors, int n_present)
{
    fct3065_model_init(&fake_bus_model, n_sensors, MP_SDIO_PULLUPS != 0);
    fake_bus_now_ns = 0;
    fake_bus_sclk_edges = 0;
    fake_bus_sclk_low_max_ns = 0;
    fake_bus_high_after_long_low_min_ns = UINT64_MAX;
    last_edge_ns = 0;
    after_long_low = 0;
    plug_event.pending = 0;
    host_ddr = 0;
    host_port = 0xFFu;
    for (int i = 0; i < n_present; i++) {
        fct3065_model_plug(&fake_bus_model, i, true, 0);
    }
}

void fake_bus_advance_to(uint64_t t_ns)
{
    if (t_ns > fake_bus_now_ns) {
        fake_bus_now_ns = t_ns;
    }
}

static void sclk(int level)
{
    fake_bus_now_ns += ACCESS_NS;
    if (plug_event.pending && fake_bus_now_ns >= plug_event.t_ns) {
        plug_event.pending = 0;
        fct3065_model_plug(&fake_bus_model, plug_event.sensor, plug_event.present != 0,
                           fake_bus_now_ns);
    }
    if (fake_bus_model.sclk != (level != 0)) {
        uint64_t d = fake_bus_now_ns - last_edge_ns;
        if (level) { /* rising: a low phase ends */
            if (d > fake_bus_sclk_low_max_ns) fake_bus_sclk_low_max_ns = d;
            after_long_low = d >= 1000000u;
        } else if (after_long_low) {
            if (d < fake_bus_high_after_long_low_min_ns) fake_bus_high_after_long_low_min_ns = d;
            after_long_low = 0;
        }
        last_edge_ns = fake_bus_now_ns;
        fake_bus_sclk_edges++;
    }
    fct3065_model_sclk(&fake_bus_model, level != 0, host_ddr, host_port, fake_bus_now_ns);
}

void bus_init(void)
{
    host_ddr = 0;
    host_port = MP_SDIO_IDLE;
    sclk(1);
}
void bus_sclk_low(void) { sclk(0); }
void bus_sclk_high(void) { sclk(1); }

void bus_sdio_drive(uint8_t level_bits)
{
    fake_bus_now_ns += 2 * ACCESS_NS;
    host_port = (uint8_t)((level_bits & MP_SENSOR_MASK) | (uint8_t)~MP_SENSOR_MASK);
    host_ddr = MP_SENSOR_MASK;
}

void bus_sdio_release(void)
{
    fake_bus_now_ns += 2 * ACCESS_NS;
    host_ddr = 0;
    host_port = MP_SDIO_IDLE;
}

uint8_t bus_sdio_get(void)
{
    fake_bus_now_ns += ACCESS_NS;
    return fct3065_model_sdio(&fake_bus_model, host_ddr, host_port);
}

void bus_delay_ns(uint32_t ns) { fake_bus_now_ns += ns; }
