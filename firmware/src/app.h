/*
 * The application: ticks the sampler, produces SAMPLE / INFO / HEALTH at their rates and
 * answers commands (protocol/spec.md S6-S8). Board-independent: main.c feeds it ticks and
 * received bytes from board_avr.c.
 */
#ifndef MP_APP_H
#define MP_APP_H

#include <stdint.h>

void app_init(uint8_t reset_cause, void (*tx_kick)(void));
/* One sampler tick; t_us = device clock at the tick, late = ticks missed before this one. */
void app_tick(uint32_t t_us, uint8_t late);
void app_rx_byte(uint8_t byte);
/* The transmit ring, drained by the UART's TX interrupt. */
#include "link.h"
extern mp_link_t app_tx_link;

#endif
