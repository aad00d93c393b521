/* The USB radio gateway's loop (gateway_core.c) against the modelled nRF24L01+ of
 * tests/fake_nrf24.h: the chip as PRX, rover packets out to the host as PAYLOAD frames, host
 * frames in as ACK payloads (at most 32 bytes each, the TX FIFO 3 deep, GW_QUEUE more waiting),
 * stale payloads dropped, and the STATUS report with its counters every 100 ms, decoded by the
 * gateway's own frame decoder as the host's would (docs/gateway.md). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_nrf24.h"
#include "fake_nrf24.h"
#include "gateway_core.h"

/* What the host receives: the raw bytes, decoded frame by frame. */
typedef struct {
    gw_decoder dec;
    uint8_t type[256], seq[256], body[256][GW_MAX_RAW], len[256];
    int n;
    int bad;
} host;

static void host_write(void *ctx, const uint8_t *data, uint8_t n) {
    host *h = ctx;
    for (uint8_t k = 0; k < n; ++k) {
        gw_frame f;
        if (gw_decoder_feed(&h->dec, data[k], &f)) {
            assert_true(h->n < 256);
            h->type[h->n] = f.type;
            h->seq[h->n] = f.seq;
            memcpy(h->body[h->n], f.body, f.body_len);
            h->len[h->n] = f.body_len;
            h->n++;
        }
    }
    h->bad = gw_decoder_bad_total(&h->dec);
}

typedef struct {
    fake_nrf chip;
    spi_bus bus;
    host h;
    gw_core g;
    uint32_t now;
} rig;

static void rig_up(rig *r) {
    memset(r, 0, sizeof *r);
    fake_init(&r->chip, &r->bus);
    r->chip.log_off = 1;
    gw_decoder_init(&r->h.dec);
    const gw_sink sink = {&r->h, host_write};
    r->now = 1000u; /* the caller's clock need not start at 0 */
    gw_core_init(&r->g, &r->bus, sink, r->now);
}

/* The host sends one PAYLOAD frame of n bytes. */
static void host_sends(rig *r, const uint8_t *data, uint8_t n, uint8_t seq) {
    uint8_t wire[GW_MAX_WIRE];
    const size_t len = gw_encode_frame(GW_FRAME_PAYLOAD, seq, data, n, wire);
    assert_true(len > 0);
    for (size_t k = 0; k < len; ++k) gw_core_host_byte(&r->g, wire[k]);
}

/* Run the loop from r->now for ms milliseconds, one pass per ms. */
static void run_ms(rig *r, uint32_t ms) {
    for (uint32_t k = 0; k < ms; ++k) gw_core_step(&r->g, ++r->now);
}

/* The last STATUS frame the host got. */
static gw_status last_status(const rig *r) {
    gw_status s;
    memset(&s, 0, sizeof s);
    for (int k = r->h.n - 1; k >= 0; --k) {
        if (r->h.type[k] == GW_FRAME_STATUS) {
            assert_int_equal(gw_status_unpack(r->h.body[k], r->h.len[k], &s), 0);
            return s;
        }
    }
    fail_msg("no STATUS frame");
    return s;
}

static void fill(uint8_t *p, uint8_t n, uint8_t seed) {
    for (uint8_t k = 0; k < n; ++k) p[k] = (uint8_t)(seed * 37u + k * 11u);
}

static void test_boot_configures_the_chip_as_prx_on_the_rovers_link(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    const uint8_t *reg = r.chip.regs;
    assert_true(r.g.radio_ok);
    assert_int_equal(reg[NRF24_CONFIG], 0x0F); /* EN_CRC, CRCO, PWR_UP, PRIM_RX */
    assert_int_equal(2400 + reg[NRF24_RF_CH], 2476);
    assert_int_equal(reg[NRF24_RF_SETUP] & (NRF24_RF_DR_LOW | NRF24_RF_DR_HIGH), NRF24_RF_DR_LOW);
    const uint8_t addr[5] = {ADDR};
    assert_memory_equal(r.chip.addr[0], addr, 5); /* pipe 0 listens on "SBRV1" */
    assert_true(reg[NRF24_EN_RXADDR] & 1u);
    assert_true(reg[NRF24_EN_AA] & 1u);           /* acks, which carry the ground's bytes */
    assert_true(reg[NRF24_DYNPD] & 1u);
    assert_int_equal(reg[NRF24_FEATURE], NRF24_FEATURE_EN_DPL | NRF24_FEATURE_EN_ACK_PAY);
    assert_int_equal(((reg[NRF24_SETUP_RETR] >> 4) + 1) * 250, 1500); /* as the rover */
    assert_int_equal(reg[NRF24_SETUP_RETR] & 0x0F, 15);
    assert_int_equal(r.chip.ce, 1); /* listening */
}

static void test_every_rover_packet_becomes_one_payload_frame_in_order(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t sent[40][32], ack[32], ack_len;
    int frames = 0;
    for (uint8_t k = 0; k < 40; ++k) {
        const uint8_t n = (uint8_t)(1u + k % 32u); /* every width 1..32 */
        fill(sent[k], n, k);
        assert_int_equal(fake_prx_packet(&r.chip, sent[k], n, 1, ack, &ack_len), 0);
        if (k % 3 == 2) run_ms(&r, 1); /* up to three wait in the RX FIFO */
    }
    run_ms(&r, 1);
    for (int k = 0; k < r.h.n; ++k) {
        if (r.h.type[k] != GW_FRAME_PAYLOAD) continue;
        assert_int_equal(r.h.len[k], 1 + frames % 32);
        assert_memory_equal(r.h.body[k], sent[frames], r.h.len[k]);
        frames++;
    }
    assert_int_equal(frames, 40);
    for (int k = 1; k < r.h.n; ++k) assert_int_equal(r.h.seq[k], (uint8_t)(r.h.seq[k - 1] + 1));
    assert_int_equal(r.h.bad, 0);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(last_status(&r).rx_packets, 40);
}

static void test_a_host_payload_rides_the_ack_of_the_rovers_next_packet(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t cmd[32], ack[32], ack_len, tele[4] = {1, 2, 3, 4};
    fill(cmd, 32, 9); /* the largest payload the gateway takes, one ACK payload */
    host_sends(&r, cmd, 32, 0);
    run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 1);
    assert_int_equal(fake_prx_packet(&r.chip, tele, 4, 1, ack, &ack_len), 0);
    assert_int_equal(ack_len, 32);
    assert_memory_equal(ack, cmd, 32);
    run_ms(&r, 1);
    assert_int_equal(fake_prx_packet(&r.chip, tele, 4, 1, ack, &ack_len), 0);
    assert_int_equal(ack_len, 0); /* confirmed by that packet: gone from the FIFO */
    run_ms(&r, GW_STATUS_PERIOD_MS);
    const gw_status s = last_status(&r);
    assert_int_equal(s.tx_packets, 1);
    assert_int_equal(s.queue_free_pct, 100);
    assert_int_equal(s.host_bad_frames, 0);
}

static void test_a_host_payload_over_32_bytes_is_rejected_not_split(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t big[33];
    fill(big, 33, 1);
    host_sends(&r, big, 33, 0);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(r.chip.tx_count, 0);
    const gw_status s = last_status(&r);
    assert_int_equal(s.host_bad_frames, 1);
    assert_int_equal(s.max_payload, 32);
    assert_int_equal(s.tx_packets, 0);
}

static void test_host_payloads_fill_fifo_then_queue_then_count_drops(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t p[8] = {0};
    const uint8_t room = GW_TX_FIFO + GW_QUEUE;
    for (uint8_t k = 0; k < room + 2u; ++k) {
        p[0] = k;
        host_sends(&r, p, 8, k);
        if (k == 0) run_ms(&r, 1); /* the first three go to the chip as soon as they can */
        if (k == 2) run_ms(&r, 1);
    }
    assert_int_equal(r.chip.tx_count, GW_TX_FIFO);
    assert_int_equal(r.g.queue_count, GW_QUEUE);
    /* the rover keeps transmitting (no stale drop); its acks carry the payloads in order */
    uint8_t tele[1] = {0}, ack[32], ack_len;
    for (uint8_t k = 0; k < room; ++k) {
        assert_int_equal(fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len), 0);
        assert_int_equal(ack_len, 8);
        assert_int_equal(ack[0], k);
        run_ms(&r, 1);
    }
    assert_int_equal(fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len), 0);
    assert_int_equal(ack_len, 0);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    const gw_status s = last_status(&r);
    assert_int_equal(s.fifo_drops, 2);
    assert_int_equal(s.tx_packets, room);
    assert_int_equal(s.max_rt, 0);
}

static void test_queue_free_pct_counts_fifo_and_queue(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t p[1] = {7};
    const uint8_t room = GW_TX_FIFO + GW_QUEUE;
    for (uint8_t used = 0; used <= room; ++used) {
        if (used) host_sends(&r, p, 1, used);
        gw_status s;
        gw_core_step(&r.g, r.now); /* loads what fits into the FIFO */
        gw_core_status(&r.g, r.now, &s);
        assert_int_equal(s.queue_free_pct, 100u * (room - used) / room);
    }
}

static void test_queue_free_pct_follows_the_rovers_confirmations(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t p[1] = {7}, tele[1] = {0}, ack[32], ack_len;
    const uint8_t room = GW_TX_FIFO + GW_QUEUE;
    host_sends(&r, p, 1, 0);
    host_sends(&r, p, 1, 1);
    run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 2);
    fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len); /* carries the first */
    run_ms(&r, 1);
    fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len); /* confirms it, carries the second */
    run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 1);
    gw_status s;
    gw_core_status(&r.g, r.now, &s);
    assert_int_equal(s.queue_free_pct, 100u * (room - 1u) / room);
}

static void test_waiting_payloads_are_dropped_after_500_ms_of_rover_silence(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t tele[2] = {5, 6}, ack[32], ack_len, p[3] = {1, 2, 3};
    assert_int_equal(fake_prx_packet(&r.chip, tele, 2, 1, ack, &ack_len), 0);
    run_ms(&r, 1); /* the rover was heard at this time */
    const uint32_t heard = r.now;
    for (uint8_t k = 0; k < 5; ++k) host_sends(&r, p, 3, k);
    run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 3);
    while (r.now - heard < GW_STALE_MS - 1u) run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 3); /* 499 ms: still waiting */
    run_ms(&r, 1);
    assert_int_equal(r.chip.tx_count, 0); /* 500 ms: FLUSH_TX */
    assert_int_equal(r.g.queue_count, 0);
    assert_int_equal(fake_prx_packet(&r.chip, tele, 2, 1, ack, &ack_len), 0);
    assert_int_equal(ack_len, 0); /* the old command never reaches the rover */
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(last_status(&r).max_rt, 5);
}

static void test_status_every_100_ms_with_uptime_and_version(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    run_ms(&r, 1000);
    int n = 0;
    for (int k = 0; k < r.h.n; ++k) {
        assert_int_equal(r.h.type[k], GW_FRAME_STATUS);
        assert_int_equal(r.h.len[k], GW_STATUS_LEN);
        gw_status s;
        assert_int_equal(gw_status_unpack(r.h.body[k], r.h.len[k], &s), 0);
        n++;
        assert_int_equal(s.uptime_ms, (uint32_t)n * GW_STATUS_PERIOD_MS);
        assert_int_equal(s.version, 1);
        assert_int_equal(s.flags, GW_FLAG_RADIO_OK); /* role bit clear: PRX */
        assert_int_equal(s.link_quality, 255);        /* nothing received yet */
        assert_int_equal(s.retries, 0);
        assert_int_equal(s.reserved, 0);
    }
    assert_int_equal(n, 1000 / GW_STATUS_PERIOD_MS);
}

static void test_a_late_loop_sends_one_status_not_a_burst(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    r.now += 350u; /* the loop was held up (a blocked UART) */
    gw_core_step(&r.g, r.now);
    gw_core_step(&r.g, r.now);
    assert_int_equal(r.h.n, 1);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(r.h.n, 2);
    assert_int_equal(last_status(&r).uptime_ms, 350u + GW_STATUS_PERIOD_MS);
}

static void test_link_quality_is_the_strong_share_of_the_last_64_packets(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t tele[1] = {0}, ack[32], ack_len;
    /* 10 packets, 3 of them strong: 254 * 3 / 10 */
    for (int k = 0; k < 10; ++k) {
        fake_prx_packet(&r.chip, tele, 1, k < 3, ack, &ack_len);
        run_ms(&r, 1);
    }
    gw_status s;
    gw_core_status(&r.g, r.now, &s);
    assert_int_equal(s.link_quality, 254 * 3 / 10);
    /* 64 strong ones push the window full of strong: 254 */
    for (int k = 0; k < 64; ++k) {
        fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len);
        run_ms(&r, 1);
    }
    gw_core_status(&r.g, r.now, &s);
    assert_int_equal(s.link_quality, 254);
    /* then 16 weak: 48 of the last 64 strong */
    for (int k = 0; k < 16; ++k) {
        fake_prx_packet(&r.chip, tele, 1, 0, ack, &ack_len);
        run_ms(&r, 1);
    }
    gw_core_status(&r.g, r.now, &s);
    assert_int_equal(s.link_quality, 254 * 48 / 64);
}

static void test_a_full_rx_fifo_counts_one_overflow_each_time_it_fills(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    uint8_t tele[1] = {0}, ack[32], ack_len;
    for (int round = 0; round < 2; ++round) {
        for (int k = 0; k < 3; ++k) {
            assert_int_equal(fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len), 0);
        }
        assert_int_equal(fake_prx_packet(&r.chip, tele, 1, 1, ack, &ack_len), -1); /* unacked */
        run_ms(&r, 1); /* found full, drained */
        run_ms(&r, 1);
    }
    gw_status s;
    gw_core_status(&r.g, r.now, &s);
    assert_int_equal(s.rx_overflows, 2);
    assert_int_equal(s.rx_packets, 6);
}

static void test_without_a_radio_it_reports_and_configures_the_chip_when_it_answers(void **state) {
    (void)state;
    rig r;
    memset(&r, 0, sizeof r);
    fake_init(&r.chip, &r.bus);
    r.chip.log_off = 1;
    r.chip.miso_stuck = 0xFF; /* no module: MISO pulled high */
    gw_decoder_init(&r.h.dec);
    const gw_sink sink = {&r.h, host_write};
    gw_core_init(&r.g, &r.bus, sink, 0);
    uint8_t p[2] = {1, 2};
    host_sends(&r, p, 2, 0);
    run_ms(&r, GW_STALE_MS + GW_STATUS_PERIOD_MS);
    gw_status s = last_status(&r);
    assert_int_equal(s.flags & GW_FLAG_RADIO_OK, 0);
    assert_int_equal(s.max_rt, 1); /* nobody to deliver it to */
    r.chip.miso_stuck = -1; /* plugged in */
    run_ms(&r, GW_RADIO_RETRY_MS);
    assert_true(last_status(&r).flags & GW_FLAG_RADIO_OK);
    assert_int_equal(r.chip.regs[NRF24_CONFIG], 0x0F);
}

static void test_a_chip_that_lost_its_configuration_is_configured_again(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_true(last_status(&r).flags & GW_FLAG_RADIO_OK);
    r.chip.regs[NRF24_CONFIG] = 0x08; /* a brown-out: the reset value, powered down */
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(last_status(&r).flags & GW_FLAG_RADIO_OK, 0);
    run_ms(&r, GW_RADIO_RETRY_MS);
    assert_true(last_status(&r).flags & GW_FLAG_RADIO_OK);
    assert_int_equal(r.chip.regs[NRF24_CONFIG], 0x0F);
}

static void test_host_bytes_across_garbage_still_deliver_whole_frames(void **state) {
    (void)state;
    rig r;
    rig_up(&r);
    const uint8_t junk[5] = {0x13, 0x37, 0x00, 0x55, 0x00}; /* two bad frames */
    for (int k = 0; k < 5; ++k) gw_core_host_byte(&r.g, junk[k]);
    gw_core_host_byte(&r.g, 0x00); /* the host's flush on open: not an error */
    uint8_t p[3] = {9, 8, 7};
    host_sends(&r, p, 3, 1);
    run_ms(&r, GW_STATUS_PERIOD_MS);
    assert_int_equal(r.chip.tx_count, 1);
    assert_memory_equal(r.chip.txf[0], p, 3);
    assert_int_equal(last_status(&r).host_bad_frames, 2);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_configures_the_chip_as_prx_on_the_rovers_link),
        cmocka_unit_test(test_every_rover_packet_becomes_one_payload_frame_in_order),
        cmocka_unit_test(test_a_host_payload_rides_the_ack_of_the_rovers_next_packet),
        cmocka_unit_test(test_a_host_payload_over_32_bytes_is_rejected_not_split),
        cmocka_unit_test(test_host_payloads_fill_fifo_then_queue_then_count_drops),
        cmocka_unit_test(test_queue_free_pct_counts_fifo_and_queue),
        cmocka_unit_test(test_queue_free_pct_follows_the_rovers_confirmations),
        cmocka_unit_test(test_waiting_payloads_are_dropped_after_500_ms_of_rover_silence),
        cmocka_unit_test(test_status_every_100_ms_with_uptime_and_version),
        cmocka_unit_test(test_a_late_loop_sends_one_status_not_a_burst),
        cmocka_unit_test(test_link_quality_is_the_strong_share_of_the_last_64_packets),
        cmocka_unit_test(test_a_full_rx_fifo_counts_one_overflow_each_time_it_fills),
        cmocka_unit_test(test_without_a_radio_it_reports_and_configures_the_chip_when_it_answers),
        cmocka_unit_test(test_a_chip_that_lost_its_configuration_is_configured_again),
        cmocka_unit_test(test_host_bytes_across_garbage_still_deliver_whole_frames),
    };
    return cmocka_run_group_tests_name("gateway_core", tests, NULL, NULL);
}
