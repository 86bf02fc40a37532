/*
 * mousepose firmware: N FCT3065 optical mouse sensors read in lock-step on a shared clock,
 * streamed as CRC-framed COBS packets (protocol/spec.md). Layers: fct3065 (chip) -> sampler
 * (schedule, counts, faults) -> app (messages, commands) -> this loop; board_avr.c is the MCU.
 */
#include <stdint.h>

#include "app.h"
#include "board.h"

#define MAIN_RX_BATCH 16u /* < the 64-byte RX ring: ~0.16 ms of line */

int main(void)
{
    board_init();
    app_init(board_reset_cause(), board_tx_kick);
    board_start_ticks();
    for (;;) { /* the ticks run in the timer interrupt */
        if (app_pending()) {
            board_framing(true);
            app_poll();
            board_framing(false);
        }
        /* A bounded batch, then the stream again: bytes arriving at the full line rate would
         * otherwise keep this loop busy past the next SAMPLE (the board's 64-byte ring holds
         * the rest meanwhile). */
        uint8_t byte;
        for (uint8_t k = 0; k < MAIN_RX_BATCH && board_rx_byte(&byte); k++) {
            app_rx_byte(byte);
        }
        board_watchdog_kick();
    }
}
