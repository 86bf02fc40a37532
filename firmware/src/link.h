/*
 * The serial link, portable part: whole frames into a transmit ring that an interrupt drains
 * (S7.5: a frame that does not fit is dropped whole and counted), and the command receiver
 * that turns bytes into checked commands (S8). The UART itself is board_avr.c; the "kick"
 * that starts transmission is injected, so host tests run this code on bytes.
 */
#ifndef MP_LINK_H
#define MP_LINK_H

#include <stdbool.h>
#include <stdint.h>

#include "messages.h"
#include "mousepose_config.h"

typedef struct {
    uint8_t buf[MP_TX_RING_SIZE];
    volatile uint16_t head; /* written by the main loop */
    volatile uint16_t tail; /* written by the TX interrupt */
    void (*kick)(void);     /* start draining (enable the UART's TX interrupt) */
    uint32_t bytes_dropped; /* S6.3 tx_bytes_dropped */
} mp_link_t;

void mp_link_init(mp_link_t *l, void (*kick)(void));
/* Frame a payload as `type` and queue it whole. false: it did not fit, nothing queued. The
 * payload is built by the caller in mp_link_payload(). */
uint8_t *mp_link_payload(void);
bool mp_link_send(mp_link_t *l, uint8_t type, uint8_t payload_len);
/* The same for a payload anywhere (the tick's SAMPLE snapshot is the payload itself). The
 * CRC table must be built (mp_crc16_init). */
bool mp_link_frame(mp_link_t *l, uint8_t type, const uint8_t *payload, uint8_t payload_len);
/* Queue raw bytes whole (the power-up delimiter of S2.4). */
bool mp_link_put(mp_link_t *l, const uint8_t *bytes, uint8_t len);
/* For the TX interrupt: next byte, or -1 when the ring is empty. Inline: it runs once per
 * byte (every 160 cycles at 1 Mbaud), so a call would cost the ISR its register saves. */
static inline int16_t mp_link_pop(mp_link_t *l)
{
    uint16_t tail = l->tail;
    if (tail == l->head) {
        return -1;
    }
    uint8_t b = l->buf[tail];
    l->tail = (uint16_t)((tail + 1u) & (MP_TX_RING_SIZE - 1u));
    return b;
}
uint16_t mp_link_free(const mp_link_t *l);

typedef struct {
    uint8_t buf[MP_CMD_BUF_SIZE];
    uint8_t len;
    uint8_t start; /* in an OVERSIZE run buf is a ring of the newest bytes, oldest at start */
    bool oversize;
} mp_cmd_rx_t;

/* Feed one received byte. At a frame's 0x00 returns how many verdicts cmd[] holds, each a
 * checked command or its NAK reason: 1, or 2 when S2.8 recovered a command glued behind
 * noise (the noise's verdict, then the command). Empty frames (S2.3) give 0. */
uint8_t mp_cmd_rx_byte(mp_cmd_rx_t *rx, uint8_t byte, mp_command_t cmd[2]);

#endif /* MP_LINK_H */
