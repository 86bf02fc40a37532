/* Fake sensor bus for host tests: implements bus_port.h (MP_HOST_TEST) on top of the
 * FCT3065 model of the virtual rig, with a simulated clock in nanoseconds. */
#ifndef MP_FAKE_BUS_H
#define MP_FAKE_BUS_H

#include <stdint.h>

#include "fct3065_model.h"

extern fct3065_model_t fake_bus_model;
extern uint64_t fake_bus_now_ns;

/* Bus time of the host's transfers so far (delays plus port accesses). */
void fake_bus_reset(int n_sensors, int n_present);
/* Jump the clock forward (between ticks); never backwards. */
void fake_bus_advance_to(uint64_t t_ns);
/* Plug or unplug sensor i when the clock passes t_ns (e.g. in the middle of a transfer). */
void fake_bus_schedule_plug(int i, int present, uint64_t t_ns);
/* SCLK edges so far: a busy-bus probe for tests. */
extern uint32_t fake_bus_sclk_edges;
/* Resync timing as the chips saw it: the longest SCLK low so far, and the shortest SCLK high
 * that followed a low of 1 ms or more (UINT64_MAX: none yet). */
extern uint64_t fake_bus_sclk_low_max_ns, fake_bus_high_after_long_low_min_ns;

#endif
