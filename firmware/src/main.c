/*
 * mousepose firmware: N FCT3065 optical mouse sensors read in lock-step on a shared clock,
 * streamed as CRC-framed COBS packets (protocol/spec.md). Layers: fct3065 (chip) -> sampler
 * (schedule, counts, faults) -> app (messages, commands) -> this loop; board_avr.c is the MCU.
 */
#include <stdint.h>

#include "app.h"
#include "board.h"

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
        uint8_t byte;
        while (board_rx_byte(&byte)) {
            app_rx_byte(byte);
        }
        board_watchdog_kick();
    }
}
