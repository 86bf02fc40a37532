/* Message payloads per protocol/spec.md S6 (device->host) and S8 (commands). */
#include "messages.h"

#include "frame.h"

/* S6.1 SAMPLE: seq u16, t_us u32, n u8, n x (status u8, x i32, y i32, quality u8). */
uint8_t mp_encode_sample(uint8_t *p, uint16_t seq, uint32_t t_us, uint8_t n,
                         const mp_sample_sensor_t *sensors)
{
    mp_put_u16(p, seq);
    mp_put_u32(p + 2, t_us);
    p[6] = n;
    uint8_t *q = p + 7;
    for (uint8_t i = 0; i < n; i++, q += 10) {
        q[0] = sensors[i].status; /* bit 7: SKIPPED (1.1) */
        mp_put_u32(q + 1, (uint32_t)sensors[i].x_counts);
        mp_put_u32(q + 5, (uint32_t)sensors[i].y_counts);
        q[9] = sensors[i].quality;
    }
    return (uint8_t)MP_SAMPLE_LEN(n);
}

/* S6.2.3 (1.4): INFO's last fields, which INFO this is and the build's timing. */
static void mp_encode_info_timing(uint8_t *q, const mp_info_t *info)
{
    q[0] = info->info_kind;
    q[1] = info->info_tag;
    mp_put_u16(q + 2, info->latch_delay_ns);
    mp_put_u16(q + 4, info->latch_jitter_ns);
    mp_put_u16(q + 6, info->latch_step_ns);
    mp_put_u16(q + 8, info->sclk_period_ns);
    mp_put_u16(q + 10, info->hold_ns);
    mp_put_u16(q + 12, info->burst_us);
    mp_put_u16(q + 14, info->resync_low_us);
    mp_put_u16(q + 16, info->resync_idle_us);
    mp_put_u16(q + 18, info->resync_skip_ticks);
    mp_put_u16(q + 20, info->resync_first_ms);
    mp_put_u16(q + 22, info->resync_max_ms);
    mp_put_u16(q + 24, info->fallback_resync_ms);
    _Static_assert(MP_INFO_TIMING_LEN == 26u, "S6.2.3 layout");
}

/* S6.2 INFO. */
uint8_t mp_encode_info(uint8_t *p, const mp_info_t *info)
{
    p[0] = info->fw_major;
    p[1] = info->fw_minor;
    p[2] = info->fw_patch;
    p[3] = info->n;
    mp_put_u16(p + 4, info->tick_hz);
    mp_put_u16(p + 6, info->frame_hz);
    mp_put_u16(p + 8, info->cpi);
    mp_put_u32(p + 10, info->baud);
    p[14] = info->wiring;
    p[15] = info->reset_cause;
    mp_put_u32(p + 16, info->build_id);
    for (uint8_t i = 0; i < info->n; i++) {
        p[20 + 2 * i] = info->product_id1[i];
        p[21 + 2 * i] = info->product_id2[i];
    }
    uint8_t *q = p + 20 + 2 * info->n;
    q[0] = info->board;
    q[1] = info->gyro; /* 1.4 */
    q[2] = info->gyro_chip;
    q[3] = info->gyro_addr;
    q[4] = info->gyro_who_am_i;
    mp_put_u16(q + 5, info->gyro_range_dps);
    mp_put_u32(q + 7, info->gyro_lsb_per_dps_x1000);
    mp_put_u16(q + 11, info->gyro_read_hz);
    mp_put_u16(q + 13, info->gyro_odr_hz);
    mp_put_u16(q + 15, info->gyro_lpf_hz);
    mp_encode_info_timing(q + 1 + MP_INFO_GYRO_LEN, info); /* after board and the gyro */
    return (uint8_t)MP_INFO_LEN(info->n);
}

/* S6.3 HEALTH. */
uint8_t mp_encode_health(uint8_t *p, const mp_health_t *h)
{
    mp_put_u32(p, h->t_us);
    mp_put_u32(p + 4, h->ticks);
    mp_put_u32(p + 8, h->tick_overruns);
    mp_put_u32(p + 12, h->frames_sent);
    mp_put_u32(p + 16, h->frames_dropped);
    mp_put_u32(p + 20, h->tx_bytes_dropped);
    mp_put_u32(p + 24, h->bad_commands);
    p[28] = h->n;
    for (uint8_t i = 0; i < h->n; i++) {
        mp_put_u16(p + 29 + 6 * i, h->reinits[i]);
        mp_put_u32(p + 31 + 6 * i, h->read_errors[i]);
    }
    return (uint8_t)MP_HEALTH_LEN(h->n);
}

/* S6.4 ACK. */
uint8_t mp_encode_ack(uint8_t *p, uint8_t tag, uint8_t cmd, uint32_t value)
{
    p[0] = tag;
    p[1] = cmd;
    mp_put_u32(p + 2, value);
    return MP_ACK_LEN;
}

/* S6.5 NAK. */
uint8_t mp_encode_nak(uint8_t *p, uint8_t tag, uint8_t cmd, uint8_t reason)
{
    p[0] = tag;
    p[1] = cmd;
    p[2] = reason;
    return MP_NAK_LEN;
}

/* S8 table: payload length (tag included) per command type, 0 = unknown. */
static uint8_t command_len(uint8_t type)
{
    switch (type) {
    case MP_CMD_GET_INFO:
    case MP_CMD_RESET_COUNTERS:
    case MP_CMD_GET_HEALTH:
        return 1;
    case MP_CMD_SET_FRAME_RATE:
    case MP_CMD_SET_CPI:
        return 3;
    case MP_CMD_PING:
        return 5;
    default:
        return 0;
    }
}

/* Checks in the order of S5.6 / S8.3: framing, CRC, version, type, length. */
void mp_decode_command(const uint8_t *body, int16_t len, mp_command_t *cmd)
{
    cmd->nak = 0;
    cmd->type = 0;
    cmd->tag = 0;
    cmd->arg = 0;
    if (len < (int16_t)(MP_HEADER_LEN + MP_CRC_LEN)) {
        cmd->nak = MP_NAK_FRAMING; /* bad COBS (len < 0) or shorter than 4 bytes */
        return;
    }
    uint8_t n = (uint8_t)(len - MP_CRC_LEN);
    if (mp_crc16(body, n) != mp_get_u16(body + n)) {
        cmd->nak = MP_NAK_BAD_CRC;
        return;
    }
    uint8_t payload_len = (uint8_t)(n - MP_HEADER_LEN);
    cmd->type = body[1];
    cmd->tag = payload_len ? body[2] : 0;
    if ((body[0] >> 4) != MP_PROTO_MAJOR) {
        cmd->nak = MP_NAK_BAD_VERSION;
        return;
    }
    uint8_t want = command_len(cmd->type);
    if (want == 0) {
        cmd->nak = MP_NAK_UNKNOWN_TYPE;
        return;
    }
    /* S5.2/S5.3: a newer minor version may append fields; ours and older must match exactly. */
    if (payload_len < want || ((body[0] & 0x0Fu) <= MP_PROTO_MINOR && payload_len != want)) {
        cmd->nak = MP_NAK_BAD_LENGTH;
        return;
    }
    if (want == 3) {
        cmd->arg = mp_get_u16(body + 3);
    } else if (want == 5) {
        cmd->arg = mp_get_u32(body + 3);
    }
}
