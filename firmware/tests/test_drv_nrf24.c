/* nRF24L01+ driver (avr/drivers/drv_nrf24): the exact SPI traffic of init, send, poll and
 * receive against golden sequences written from the nRF24L01+ Product Specification v1.0
 * (section 8.3 SPI commands: the command byte first, STATUS clocked out with it; table 28
 * register map), with the fake chip of fake_nrf24.h (the register file and the 3-deep FIFOs,
 * STATUS / FIFO answered like the datasheet says). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_nrf24.h"
#include "fake_nrf24.h"
#include "rc_test_util.h"

static void up(fake_nrf *f, spi_bus *bus, nrf24 *d) {
    fake_init(f, bus);
    nrf24_config c;
    nrf24_config_default(&c);
    assert_int_equal(nrf24_init(d, bus, &c), DRV_OK);
    f->n = 0;
}

static void test_init_spi_traffic_is_the_datasheet_sequence(void **state) {
    (void)state;
    const uint32_t golden[] = {
        CE(0),                             /* standby while configuring */
        SEL, 0x20, 0x0C, DES,              /* W CONFIG: EN_CRC, CRCO (2 bytes), powered down */
        SEL, 0x24, 0x5F, DES,              /* W SETUP_RETR: ARD 5 (1500 us), ARC 15 */
        SEL, 0x26, 0x22, DES,              /* W RF_SETUP: RF_DR_LOW (250 kbps), RF_PWR 01 */
        SEL, 0x25, 76, DES,                /* W RF_CH: 76 = 2476 MHz */
        SEL, 0x23, 0x03, DES,              /* W SETUP_AW: 5-byte addresses */
        SEL, 0x03, 0xFF, DES,              /* R SETUP_AW: is a chip there? */
        SEL, 0x2A, ADDR, DES,              /* W RX_ADDR_P0, LSByte first */
        SEL, 0x30, ADDR, DES,              /* W TX_ADDR */
        SEL, 0x21, 0x01, DES,              /* W EN_AA: ENAA_P0 */
        SEL, 0x22, 0x01, DES,              /* W EN_RXADDR: ERX_P0 */
        SEL, 0x3D, 0x06, DES,              /* W FEATURE: EN_DPL, EN_ACK_PAY */
        SEL, 0x3C, 0x01, DES,              /* W DYNPD: DPL_P0 */
        SEL, 0x1D, 0xFF, DES,              /* R FEATURE: an nRF24L01+? */
        SEL, 0x27, 0x70, DES,              /* W STATUS: clear RX_DR, TX_DS, MAX_RT */
        SEL, 0xE2, DES,                    /* FLUSH_RX */
        SEL, 0xE1, DES,                    /* FLUSH_TX */
        SEL, 0x20, 0x0E, DES,              /* W CONFIG: + PWR_UP, PRIM_RX 0 (PTX) */
        DLY(5000),                         /* Tpd2stby */
        CE(1),                             /* Standby-II: sends what the TX FIFO holds */
    };
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    fake_init(&f, &bus);
    nrf24_config c;
    nrf24_config_default(&c);
    assert_int_equal(nrf24_init(&d, &bus, &c), DRV_OK);
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
}

/* The register file after init, decoded by the datasheet's field definitions, is the link the
 * gateway (gateway/gateway_core.c: channel 76, 250 kbps, ARD 1500 us / ARC 15, dynamic
 * payloads, ACK payloads, "SBRV1") and protocol/nrf24.py's LinkConfig defaults describe. */
static void test_registers_after_init_describe_the_gateways_link(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t *r = f.regs;
    assert_int_equal(2400 + r[NRF24_RF_CH], 2476);                    /* MHz */
    assert_true(r[NRF24_RF_SETUP] & NRF24_RF_DR_LOW);                 /* 250 kbps ... */
    assert_false(r[NRF24_RF_SETUP] & NRF24_RF_DR_HIGH);
    assert_int_equal(((r[NRF24_SETUP_RETR] >> 4) + 1) * 250, 1500);   /* ARD, us */
    assert_int_equal(r[NRF24_SETUP_RETR] & 0x0F, 15);                 /* ARC */
    assert_int_equal(r[NRF24_SETUP_AW] + 2, 5);                       /* address bytes */
    const uint8_t addr[5] = {ADDR};
    assert_memory_equal(f.addr[2], addr, 5);                          /* TX_ADDR */
    assert_memory_equal(f.addr[0], addr, 5);                          /* acks come back here */
    assert_true(r[NRF24_CONFIG] & NRF24_CONFIG_PWR_UP);
    assert_false(r[NRF24_CONFIG] & NRF24_CONFIG_PRIM_RX);             /* PTX */
    assert_int_equal(r[NRF24_CONFIG] & 0x0C, 0x0C);                   /* CRC on, 2 bytes */
    assert_true(r[NRF24_EN_AA] & 1);
    assert_true(r[NRF24_DYNPD] & 1);
    assert_int_equal(r[NRF24_FEATURE] & 0x06, 0x06);
    assert_int_equal(f.ce, 1);
    assert_int_equal(f.tx_count + f.rx_count, 0);
}

static void test_air_rate_and_power_bits(void **state) {
    (void)state;
    nrf24_config c;
    nrf24_config_default(&c);
    const uint8_t rate_bits[3] = {0x20, 0x00, 0x08}; /* RF_DR_LOW / none / RF_DR_HIGH */
    for (uint8_t rate = 0; rate < 3u; ++rate) {
        for (uint8_t pwr = 0; pwr < 4u; ++pwr) {
            c.air_rate = rate;
            c.power = pwr;
            assert_int_equal(nrf24_rf_setup(&c), rate_bits[rate] | (pwr << 1));
        }
    }
}

static void test_no_chip_or_a_non_plus_chip_is_refused_with_ce_low(void **state) {
    (void)state;
    const int stuck[2] = {0x00, 0xFF};
    for (int k = 0; k < 2; ++k) {
        fake_nrf f;
        spi_bus bus;
        nrf24 d;
        fake_init(&f, &bus);
        f.miso_stuck = stuck[k];
        nrf24_config c;
        nrf24_config_default(&c);
        assert_int_equal(nrf24_init(&d, &bus, &c), DRV_ERR_DEVICE);
        assert_int_equal(f.log[f.n - 3], 0x03u); /* stopped at the SETUP_AW read-back */
        assert_int_equal(f.ce, 0);
    }
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    fake_init(&f, &bus);
    f.plus = 0;
    nrf24_config c;
    nrf24_config_default(&c);
    assert_int_equal(nrf24_init(&d, &bus, &c), DRV_ERR_DEVICE);
    assert_int_equal(f.ce, 0);
    assert_false(f.regs[NRF24_CONFIG] & NRF24_CONFIG_PWR_UP);
}

static void test_out_of_range_config_is_refused_before_any_spi_traffic(void **state) {
    (void)state;
    nrf24_config bad[5];
    for (int k = 0; k < 5; ++k) nrf24_config_default(&bad[k]);
    bad[0].channel = 126;
    bad[1].air_rate = 3;
    bad[2].power = 4;
    bad[3].ard = 16;
    bad[4].arc = 16;
    for (int k = 0; k < 5; ++k) {
        fake_nrf f;
        spi_bus bus;
        nrf24 d;
        fake_init(&f, &bus);
        assert_int_equal(nrf24_init(&d, &bus, &bad[k]), DRV_ERR_DEVICE);
        assert_int_equal(f.n, 0);
    }
}

static void test_send_checks_the_fifo_then_writes_the_payload(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t p[3] = {0xFD, 0x09, 0x00};
    assert_int_equal(nrf24_send(&d, p, 3), DRV_OK);
    const uint32_t golden[] = {
        SEL, 0xFF, DES,                 /* NOP: STATUS, TX_FULL clear */
        SEL, 0xA0, 0xFD, 0x09, 0x00, DES, /* W_TX_PAYLOAD */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(f.tx_count, 1);
    assert_int_equal(f.txn[0], 3);
    assert_memory_equal(f.txf[0], p, 3);
}

static void test_full_tx_fifo_refuses_a_fourth_payload_with_only_a_nop(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    uint8_t p[32];
    for (int k = 0; k < 32; ++k) p[k] = (uint8_t)k;
    for (int k = 0; k < 3; ++k) assert_int_equal(nrf24_send(&d, p, 32), DRV_OK);
    f.n = 0;
    assert_int_equal(nrf24_send(&d, p, 1), DRV_ERR_BUSY);
    const uint32_t golden[] = {SEL, 0xFF, DES};
    assert_log(&f, golden, 3);
    assert_int_equal(nrf24_send(&d, p, 0), DRV_ERR_DEVICE);
    assert_int_equal(nrf24_send(&d, p, 33), DRV_ERR_DEVICE);
    assert_int_equal(f.n, 3);
}

static void test_poll_after_an_ack_counts_sent_and_retries_and_clears_tx_ds(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t p[1] = {7};
    nrf24_send(&d, p, 1);
    fake_tx_done(&f, 1, 2);
    f.n = 0;
    const uint8_t st = nrf24_poll(&d);
    assert_true(st & NRF24_STATUS_TX_DS);
    const uint32_t golden[] = {
        SEL, 0xFF, DES,       /* NOP: STATUS with TX_DS */
        SEL, 0x08, 0xFF, DES, /* R OBSERVE_TX: ARC_CNT */
        SEL, 0x27, 0x20, DES, /* W STATUS: clear TX_DS */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(d.sent, 1);
    assert_int_equal(d.retries, 2);
    assert_int_equal(d.lost, 0);
    assert_int_equal(f.flags, 0);
    f.n = 0;
    nrf24_poll(&d); /* nothing new: one NOP */
    assert_int_equal(f.n, 3);
}

static void test_poll_after_max_rt_flushes_the_tx_fifo_and_counts_a_loss(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t p[2] = {1, 2};
    nrf24_send(&d, p, 2);
    nrf24_send(&d, p, 2);
    fake_tx_done(&f, 0, 15);
    f.n = 0;
    nrf24_poll(&d);
    const uint32_t golden[] = {
        SEL, 0xFF, DES,       /* NOP: STATUS with MAX_RT */
        SEL, 0x08, 0xFF, DES, /* R OBSERVE_TX */
        SEL, 0xE1, DES,       /* FLUSH_TX: the stuck payload and the one behind it */
        SEL, 0x27, 0x10, DES, /* W STATUS: clear MAX_RT, the chip may transmit again */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(d.lost, 1);
    assert_int_equal(d.retries, 15);
    assert_int_equal(f.tx_count, 0);
    assert_int_equal(f.flags, 0);
}

static void test_receive_reads_width_then_payload_then_clears_rx_dr(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t ack1[5] = {'h', 'e', 'l', 'l', 'o'}, ack2[2] = {0xFD, 0x1C};
    fake_rx_arrives(&f, ack1, 5);
    fake_rx_arrives(&f, ack2, 2);
    nrf24_poll(&d);
    f.n = 0;
    uint8_t buf[32];
    assert_int_equal(nrf24_receive(&d, buf), 5);
    const uint32_t golden[] = {
        SEL, 0x60, 0xFF, DES,                         /* R_RX_PL_WID */
        SEL, 0x61, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, DES, /* R_RX_PAYLOAD, 5 bytes */
        SEL, 0x27, 0x40, DES,                         /* W STATUS: clear RX_DR */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_memory_equal(buf, ack1, 5);
    assert_int_equal(nrf24_receive(&d, buf), 2); /* the STATUS of the clear said: more */
    assert_memory_equal(buf, ack2, 2);
    const size_t n = f.n;
    assert_int_equal(nrf24_receive(&d, buf), 0); /* and now: empty, no SPI traffic */
    assert_int_equal(f.n, n);
    assert_int_equal(d.received, 2);
    assert_int_equal(f.rx_count, 0);
}

static void test_corrupt_payload_width_flushes_the_rx_fifo(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t junk[1] = {0};
    fake_rx_arrives(&f, junk, 1);
    f.rxn[0] = 40; /* R_RX_PL_WID above 32: datasheet 7.3.4, flush */
    nrf24_poll(&d);
    f.n = 0;
    uint8_t buf[32];
    assert_int_equal(nrf24_receive(&d, buf), 0);
    const uint32_t golden[] = {
        SEL, 0x60, 0xFF, DES, /* R_RX_PL_WID: 40 */
        SEL, 0xE2, DES,       /* FLUSH_RX */
        SEL, 0x27, 0x40, DES, /* W STATUS: clear RX_DR */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(d.rx_dropped, 1);
    assert_int_equal(f.rx_count, 0);
    assert_int_equal(nrf24_receive(&d, buf), 0);
    assert_int_equal(f.n, sizeof golden / sizeof golden[0]);
}

static void test_ack_payload_for_a_pipe_uses_its_command(void **state) {
    (void)state;
    fake_nrf f;
    spi_bus bus;
    nrf24 d;
    up(&f, &bus, &d);
    const uint8_t p[2] = {0xAB, 0xCD};
    assert_int_equal(nrf24_write_ack_payload(&d, 1, p, 2), DRV_OK);
    const uint32_t golden[] = {SEL, 0xFF, DES, SEL, 0xA9, 0xAB, 0xCD, DES}; /* 1010 1PPP */
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(nrf24_write_ack_payload(&d, 6, p, 2), DRV_ERR_DEVICE);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_spi_traffic_is_the_datasheet_sequence),
        cmocka_unit_test(test_registers_after_init_describe_the_gateways_link),
        cmocka_unit_test(test_air_rate_and_power_bits),
        cmocka_unit_test(test_no_chip_or_a_non_plus_chip_is_refused_with_ce_low),
        cmocka_unit_test(test_out_of_range_config_is_refused_before_any_spi_traffic),
        cmocka_unit_test(test_send_checks_the_fifo_then_writes_the_payload),
        cmocka_unit_test(test_full_tx_fifo_refuses_a_fourth_payload_with_only_a_nop),
        cmocka_unit_test(test_poll_after_an_ack_counts_sent_and_retries_and_clears_tx_ds),
        cmocka_unit_test(test_poll_after_max_rt_flushes_the_tx_fifo_and_counts_a_loss),
        cmocka_unit_test(test_receive_reads_width_then_payload_then_clears_rx_dr),
        cmocka_unit_test(test_corrupt_payload_width_flushes_the_rx_fifo),
        cmocka_unit_test(test_ack_payload_for_a_pipe_uses_its_command),
    };
    return cmocka_run_group_tests_name("drv_nrf24", tests, NULL, NULL);
}
