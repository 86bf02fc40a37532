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
    /* MP_TX_RING_SIZE bytes, 256-aligned: the AVR's transmit interrupt finds the ring's end
     * by the address's high byte alone (board_avr.c). Outside the struct, which would
     * otherwise be padded to the next 256 bytes (245 bytes of the 328P's 2 KiB). */
    uint8_t *buf;
    uint8_t *volatile head; /* next byte to write; written by the main loop */
    uint8_t *volatile tail; /* next byte to send; written by the TX interrupt (not on the
                             * AVR: there it lives in GPIOR1/GPIOR2, see mp_link_tail) */
    void (*kick)(void);     /* start draining (enable the UART's TX interrupt) */
    uint32_t bytes_dropped; /* S6.3 tx_bytes_dropped */
} mp_link_t;

/* The transmit interrupt's read pointer. On the AVR (one link, the UART's) it is kept in the
 * general-purpose I/O registers GPIOR1 (low) / GPIOR2 (high), which in/out reach in one cycle
 * without touching SREG: the interrupt then needs 3 registers and no SREG save. */
#if defined(__AVR__) && !defined(MP_HOST_TEST)
#include <avr/io.h>
static inline uint8_t *mp_link_tail(const mp_link_t *l)
{
    (void)l;
    return (uint8_t *)(GPIOR1 | (uint16_t)GPIOR2 << 8);
}
static inline void mp_link_set_tail(mp_link_t *l, uint8_t *tail)
{
    (void)l;
    GPIOR1 = (uint8_t)(uint16_t)tail;
    GPIOR2 = (uint8_t)((uint16_t)tail >> 8);
}
#else
static inline uint8_t *mp_link_tail(const mp_link_t *l) { return l->tail; }
static inline void mp_link_set_tail(mp_link_t *l, uint8_t *tail) { l->tail = tail; }
#endif

void mp_link_init(mp_link_t *l, uint8_t *ring, void (*kick)(void));
/* Frame a payload as `type` and queue it whole. false: it did not fit, nothing queued. The
 * payload is built by the caller in mp_link_payload(). */
uint8_t *mp_link_payload(void);
bool mp_link_send(mp_link_t *l, uint8_t type, uint8_t payload_len);
/* The same for a payload anywhere (the tick's SAMPLE snapshot is the payload itself). */
bool mp_link_frame(mp_link_t *l, uint8_t type, const uint8_t *payload, uint8_t payload_len);
/* The same, queued only if `keep` bytes stay free after it (room kept for answers, S8.1). */
bool mp_link_frame_keep(mp_link_t *l, uint8_t type, const uint8_t *payload, uint8_t payload_len,
                        uint16_t keep);
bool mp_link_send_keep(mp_link_t *l, uint8_t type, uint8_t payload_len, uint16_t keep);
/* Queue raw bytes whole (the power-up delimiter of S2.4). */
bool mp_link_put(mp_link_t *l, const uint8_t *bytes, uint8_t len);
/* For a transmit interrupt in C (the host tests): next byte, or -1 when the ring is empty. */
static inline int16_t mp_link_pop(mp_link_t *l)
{
    uint8_t *tail = mp_link_tail(l);
    if (tail == l->head) {
        return -1;
    }
    uint8_t b = *tail++;
    mp_link_set_tail(l, tail == l->buf + MP_TX_RING_SIZE ? l->buf : tail);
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
