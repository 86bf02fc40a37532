/*
 * The application: ticks the sampler, produces SAMPLE / INFO / HEALTH at their rates and
 * answers commands (protocol/spec.md S6-S8). Board-independent.
 *
 * Two contexts: app_tick() runs in the timer interrupt (the sensors are read at a fixed
 * instant whatever the main loop is doing) and only snapshots what a frame needs;
 * app_poll() runs in the main loop and does the framing, the sending and the commands. A
 * snapshot the main loop has not framed yet when the next is due is dropped and counted
 * (seq moves on), so framing can never delay the sensor reads.
 */
#ifndef MP_APP_H
#define MP_APP_H

#include <stdbool.h>
#include <stdint.h>

#include "link.h"

/* The transmit ring, drained by the UART's TX interrupt (global: a fixed address for it). */
extern mp_link_t app_tx_link;
extern uint8_t app_tx_ring[MP_TX_RING_SIZE]; /* its ring, 256-aligned */

void app_init(uint8_t reset_cause, void (*tx_kick)(void));
/* One sampler tick (interrupt context); t_us = device clock at the tick, skipped = ticks
 * that could not start because the previous one was still running. */
void app_tick(uint32_t t_us, uint8_t skipped);
/* Main loop: whether the ticks left something to frame; app_poll() frames and queues it. */
bool app_pending(void);
void app_poll(void);
void app_rx_byte(uint8_t byte);

#endif
