/* simavr_pty: the ATmega2560 firmware in simavr, its UART0 on a pty, paced to the wall clock.
 *
 *   build/host/simavr_pty [-m MCU] [-f HZ] [-s SPEED] [-p STATS_S] [-d DURATION_S] [-l LINK]
 *                         [--eeprom-in FILE] [--eeprom-out FILE] ELF
 *
 * Loads ELF (build/avr/rover_core_uart0.elf: the flight build with its radio on UART0) into
 * libsimavr at -f HZ (16 MHz), opens a pty in raw mode and pumps bytes both ways between it and
 * the simulated UART0: what the firmware writes to UDR0 goes to the pty, what a program writes
 * to the pty (the bridge's serial-raw:PORT endpoint, a ground station) goes into UDR0 at the
 * UART's own byte rate. simavr's UART queues received bytes in a 64-byte FIFO and says so with
 * its XOFF (FIFO full) and XON (FIFO drained) IRQs: bytes wait here while XOFF holds, so input
 * is never overrun in the simulator (the firmware's own ring can still overflow, as on the
 * board, and counts it).
 *
 * The board around the AVR (avr/simavr_board.c), as the rover at rest, level, on a charged
 * pack: two MPU-6050s on the TWI bus (0x68 pendulum, 0x69 differential box: WHO_AM_I,
 * configuration writes, 14-byte bursts of a still IMU), 3.509 V on ADC0 (a 28.07 V pack through 1:8) and 2.553 V on ADC1
 * (ACS712-30A at 0.8 A), AVcc 5 V; two LS7366R encoder counters at rest on the SPI (SS/ on
 * PL3 = pin 46 and PL4 = pin 45: MDR0/MDR1 written and read back, CNTR 0, LOAD OTR / RD OTR;
 * the cycles between the two chips' LOAD OTR go out in TICKSTATS as "ls7366r") and encoder
 * pins that never change (the PCINT build). Two simavr 1.6 TWI bugs are corrected there as
 * the chip behaves (datasheet 2549Q section 24): SLA+W is reported as a data
 * byte (0x28/0x30 for 0x18/0x20) and writing TWINT does not clear it without the TWI interrupt.
 *
 * Pacing: every 1 ms of AVR time the harness compares the AVR's cycle count with the wall clock
 * and sleeps until they agree (SPEED x real time; -s 0: as fast as it goes). When the host cannot
 * keep up it never bursts to catch up (the firmware's failsafe timer would see the ground
 * station's commands bunched): the lag over 50 ms is dropped and counted as a slip.
 *
 * EEPROM: --eeprom-in FILE loads a raw binary image (at most the MCU's EEPROM, 4096 B on the
 * ATmega2560; the rest stays erased, 0xFF) before the run; --eeprom-out FILE writes the whole
 * EEPROM there when the run ends (signal, duration, or the AVR stopping). Both may name the
 * same file: a power cycle is two runs.
 *
 * Output, on stdout, one line each (simavr's own chatter goes to stderr):
 *   SIMAVR_PTY {"pty": "/dev/pts/N", "link": LINK|null, "mcu": ..., "f_cpu_hz": ..., ...}
 *   TICKSTATS {...}   every STATS_S of AVR time (default 1) and at exit: the firmware's
 *                     rc_loop_stats read from its RAM (cycles per tick by mode, overruns, the
 *                     period in cycles), the pacing (AVR seconds, wall seconds, slips), the
 *                     UART byte counts both ways, and the signing store's state
 *                     (rc_sign_store, drv_sign_store.h: key state, records saved)
 * Exits 0 on SIGTERM/SIGINT or after -d DURATION_S of AVR time, 1 when the AVR crashes or stops,
 * 2 on a bad argument or an ELF that does not load (one line on stderr).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_adc.h>
#include <avr_eeprom.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_twi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>

#include "simavr_board.h"

#define SRAM_SYMBOL_BASE 0x800000u /* where avr-ld puts data addresses */
#define IN_BUF 65536u              /* host -> AVR bytes waiting for the UART */
#define OUT_BUF 65536u             /* AVR -> host bytes waiting for the pty */
#define MAX_SLIP_S 0.05
#define N_MODES 4
static const char *const MODE_NAMES[N_MODES] = {"calibrating", "disarmed", "armed", "failsafe"};

/* rc_loop_stats in avr/main.c, version 1: byte offsets (avr-gcc packs, little endian) */
enum {
    LS_VERSION = 0,
    LS_SEQ = 4,
    LS_PERIOD = 8,
    LS_OVERRUNS = 12,
    LS_MODE0 = 16,
    LS_MODE_SIZE = 20, /* n, min, max: u32; sum: u64 */
    LS_SIZE = LS_MODE0 + N_MODES * LS_MODE_SIZE
};

static volatile sig_atomic_t stop_requested;

static struct {
    avr_t *avr;
    avr_irq_t *uart_in;
    int master, slave;
    uint8_t in[IN_BUF];
    uint32_t in_head, in_tail; /* ring: head = next write */
    uint8_t out[OUT_BUF];
    uint32_t out_len;
    int flow_on; /* the UART FIFO takes bytes (not XOFF) */
    uint64_t rx_bytes, tx_bytes, rx_dropped, tx_dropped;
    uint32_t stats_addr; /* index of rc_loop_stats in avr->data, 0 = not found */
    uint32_t sign_addr;  /* index of rc_sign_store in avr->data, 0 = not found */
} h;

static void on_signal(int sig) {
    (void)sig;
    stop_requested = 1;
}

static double wall_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- the UART's IRQs ------------------------------------------------------------------------ */

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    h.tx_bytes++;
    if (h.out_len < OUT_BUF) {
        h.out[h.out_len++] = (uint8_t)value;
    } else {
        h.tx_dropped++; /* nobody reads the pty: the line drops it, as a cable would */
    }
}

static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    if (value) h.flow_on = 1;
}

static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    h.flow_on = !value;
}

/* Host bytes into the UART's FIFO until it says it is full. */
static void pump_in(void) {
    while (h.flow_on && h.in_tail != h.in_head) {
        const uint8_t c = h.in[h.in_tail];
        h.in_tail = (h.in_tail + 1u) % IN_BUF;
        h.rx_bytes++;
        avr_raise_irq(h.uart_in, c);
    }
}

/* ---- the pty -------------------------------------------------------------------------------- */

static void read_pty(void) {
    for (;;) {
        const uint32_t free_total = (h.in_tail + IN_BUF - h.in_head - 1u) % IN_BUF;
        if (free_total == 0u) {
            uint8_t sink[256]; /* a host that floods faster than the UART: the excess is lost */
            const ssize_t n = read(h.master, sink, sizeof sink);
            if (n <= 0) return;
            h.rx_dropped += (uint64_t)n;
            continue;
        }
        const uint32_t contiguous = h.in_head >= h.in_tail ? IN_BUF - h.in_head : free_total;
        const uint32_t want = contiguous < free_total ? contiguous : free_total;
        const ssize_t n = read(h.master, &h.in[h.in_head], want);
        if (n <= 0) return; /* EAGAIN, or EIO while no program has the pty open */
        h.in_head = (h.in_head + (uint32_t)n) % IN_BUF;
    }
}

static void write_pty(void) {
    if (h.out_len == 0u) return;
    const ssize_t n = write(h.master, h.out, h.out_len);
    if (n <= 0) {
        if (n < 0 && errno != EAGAIN && errno != EINTR) {
            h.tx_dropped += h.out_len;
            h.out_len = 0;
        }
        return;
    }
    memmove(h.out, h.out + n, h.out_len - (uint32_t)n);
    h.out_len -= (uint32_t)n;
}

/* Wait up to timeout_s for pty input (0: just check). */
static void wait_pty(double timeout_s) {
    struct pollfd p = {h.master, POLLIN, 0};
    struct timespec ts = {0, 0};
    if (timeout_s > 0.0) {
        ts.tv_sec = (time_t)timeout_s;
        ts.tv_nsec = (long)((timeout_s - (double)ts.tv_sec) * 1e9);
    }
    if (ppoll(&p, 1, &ts, NULL) > 0 && (p.revents & POLLIN)) read_pty();
}

/* ---- the firmware's tick statistics --------------------------------------------------------- */

static uint64_t ram_at(uint32_t base, uint32_t at, int bytes) {
    uint64_t v = 0;
    for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | h.avr->data[base + at + (uint32_t)i];
    return v;
}

static uint64_t ram_le(uint32_t at, int bytes) { return ram_at(h.stats_addr, at, bytes); }

/* rc_sign_store (drv_sign_store.h sign_store, version 1): byte offsets (avr-gcc packs) */
enum { SS_VERSION = 0, SS_KEY = 1, SS_HAVE_TS = 2, SS_BOOT_SEQ = 3, SS_BOOT_TS = 4,
       SS_SAVED_TS = 12, SS_SAVES = 20, SS_NEXT_SEQ = 22 };
static const char *const KEY_STATES[3] = {"none", "ok", "bad"};

static void print_sign_store(FILE *out) {
    const uint32_t b = h.sign_addr;
    if (!b || ram_at(b, SS_VERSION, 1) != 1u || ram_at(b, SS_KEY, 1) > 2u) {
        fprintf(out, ", \"sign_store\": null");
        return;
    }
    fprintf(out,
            ", \"sign_store\": {\"key\": \"%s\", \"have_ts\": %d, \"boot_seq\": %llu, "
            "\"boot_ts\": %llu, \"saved_ts\": %llu, \"saves\": %llu, \"next_seq\": %llu}",
            KEY_STATES[ram_at(b, SS_KEY, 1)], (int)ram_at(b, SS_HAVE_TS, 1),
            (unsigned long long)ram_at(b, SS_BOOT_SEQ, 1),
            (unsigned long long)ram_at(b, SS_BOOT_TS, 8),
            (unsigned long long)ram_at(b, SS_SAVED_TS, 8),
            (unsigned long long)ram_at(b, SS_SAVES, 2),
            (unsigned long long)ram_at(b, SS_NEXT_SEQ, 1));
}

static void print_stats(FILE *out, double sim_s, double wall_s, uint64_t slips, double slip_s,
                        const char *reason) {
    /* caught mid-update (seq odd, ~100 cycles in 160 000): let the loop finish it */
    for (int i = 0; h.stats_addr && (ram_le(LS_SEQ, 4) & 1u) && i < 100000; ++i) {
        const int state = avr_run(h.avr);
        if (state == cpu_Done || state == cpu_Crashed || state == cpu_Stopped) break;
    }
    fprintf(out,
            "TICKSTATS {\"sim_s\": %.6f, \"wall_s\": %.6f, \"realtime_factor\": %.4f, "
            "\"slips\": %llu, \"slip_s\": %.6f, \"uart\": {\"rx_bytes\": %llu, \"rx_dropped\": %llu, "
            "\"tx_bytes\": %llu, \"tx_dropped\": %llu}, \"twi_messages\": %llu",
            sim_s, wall_s, wall_s > 0.0 ? sim_s / wall_s : 0.0, (unsigned long long)slips, slip_s,
            (unsigned long long)h.rx_bytes, (unsigned long long)h.rx_dropped,
            (unsigned long long)h.tx_bytes, (unsigned long long)h.tx_dropped,
            (unsigned long long)board.twi_msgs);
    fprintf(out,
            ", \"ls7366r\": {\"loads\": [%llu, %llu], \"skew_cycles_max\": %llu, "
            "\"skew_cycles_mean\": %.1f}",
            (unsigned long long)board.ls[0].loads, (unsigned long long)board.ls[1].loads,
            (unsigned long long)board.ls_skew_max,
            board.ls_skew_n ? (double)board.ls_skew_sum / (double)board.ls_skew_n : 0.0);
    if (h.stats_addr && ram_le(LS_VERSION, 4) == 1u && (ram_le(LS_SEQ, 4) & 1u) == 0u) {
        fprintf(out, ", \"period_cycles\": %llu, \"overruns\": %llu, \"by_mode\": {",
                (unsigned long long)ram_le(LS_PERIOD, 4), (unsigned long long)ram_le(LS_OVERRUNS, 4));
        int first = 1;
        for (int m = 0; m < N_MODES; ++m) {
            const uint32_t at = LS_MODE0 + (uint32_t)m * LS_MODE_SIZE;
            const uint64_t n = ram_le(at, 4);
            if (n == 0u) continue;
            fprintf(out, "%s\"%s\": {\"n\": %llu, \"min\": %llu, \"max\": %llu, \"sum\": %llu}",
                    first ? "" : ", ", MODE_NAMES[m], (unsigned long long)n,
                    (unsigned long long)ram_le(at + 4, 4), (unsigned long long)ram_le(at + 8, 4),
                    (unsigned long long)ram_le(at + 12, 8));
            first = 0;
        }
        fputc('}', out);
    } else {
        fprintf(out, ", \"by_mode\": null");
    }
    print_sign_store(out);
    fprintf(out, ", \"reason\": \"%s\"}\n", reason);
    fflush(out);
}

static uint32_t find_symbol(const elf_firmware_t *fw, const char *name) {
    for (uint32_t i = 0; i < fw->symbolcount; ++i) {
        const avr_symbol_t *s = fw->symbol[i];
        if (strcmp(s->symbol, name) == 0 && s->addr >= SRAM_SYMBOL_BASE) {
            return s->addr - SRAM_SYMBOL_BASE;
        }
    }
    return 0;
}

/* ---- main ----------------------------------------------------------------------------------- */

static int usage(const char *why) {
    fprintf(stderr,
            "simavr_pty: %s - usage: simavr_pty [-m MCU] [-f HZ] [-s SPEED (0 = flat out)] "
            "[-p STATS_S] [-d DURATION_S] [-l LINK] [--eeprom-in FILE] [--eeprom-out FILE] "
            "FIRMWARE.elf\n",
            why);
    return 2;
}

static int parse_double(const char *s, double *v) {
    char *end = NULL;
    errno = 0;
    *v = strtod(s, &end);
    return errno == 0 && end != s && *end == '\0';
}

/* ---- the EEPROM image ----------------------------------------------------------------------- */

static uint8_t eeprom_img[65536];

/* Read and check the image (before the firmware loads: no simavr chatter before our line). */
static long eeprom_read(const char *path) {
    const uint32_t size = (uint32_t)h.avr->e2end + 1u;
    uint8_t *img = eeprom_img;
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "simavr_pty: cannot read the EEPROM image %s (%s) - give a raw binary "
                        "file (spherebench keygen --eeprom makes one as Intel HEX)\n",
                path, strerror(errno));
        return -1;
    }
    const size_t n = fread(img, 1, sizeof eeprom_img, f);
    fclose(f);
    if (n == 0u || n > size) {
        fprintf(stderr, "simavr_pty: the EEPROM image %s is %zu bytes, the %s has %u - give 1 to "
                        "%u raw bytes\n",
                path, n, h.avr->mmcu, size, size);
        return -1;
    }
    return (long)n;
}

static void eeprom_set(long n) {
    avr_eeprom_desc_t d = {.ee = eeprom_img, .offset = 0, .size = (uint32_t)n};
    avr_ioctl(h.avr, AVR_IOCTL_EEPROM_SET, &d); /* returns -1 on success in simavr 1.6 */
}

/* The whole EEPROM into path (through path.new and a rename: never half a file). */
static int eeprom_dump(const char *path) {
    static uint8_t img[65536];
    const uint32_t size = (uint32_t)h.avr->e2end + 1u;
    avr_eeprom_desc_t d = {.ee = img, .offset = 0, .size = size};
    avr_ioctl(h.avr, AVR_IOCTL_EEPROM_GET, &d);
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.new", path);
    FILE *f = fopen(tmp, "wb");
    if (!f || fwrite(img, 1, size, f) != size || fclose(f) != 0) {
        fprintf(stderr, "simavr_pty: cannot write the EEPROM image %s (%s)\n", path,
                strerror(errno));
        return -1;
    }
    if (rename(tmp, path) != 0) {
        fprintf(stderr, "simavr_pty: cannot write the EEPROM image %s (%s)\n", path,
                strerror(errno));
        return -1;
    }
    return 0;
}

int main(int argc, char **argv) {
    const char *mcu = "atmega2560";
    const char *link = NULL;
    const char *eeprom_in = NULL, *eeprom_out = NULL;
    enum { OPT_EEPROM_IN = 1000, OPT_EEPROM_OUT };
    static const struct option longopts[] = {
        {"eeprom-in", required_argument, NULL, OPT_EEPROM_IN},
        {"eeprom-out", required_argument, NULL, OPT_EEPROM_OUT},
        {NULL, 0, NULL, 0},
    };
    double freq = 16e6, speed = 1.0, stats_period = 1.0, duration = 0.0;
    int opt;
    opterr = 0; /* our one line, not getopt's */
    while ((opt = getopt_long(argc, argv, "m:f:s:p:d:l:", longopts, NULL)) != -1) {
        double v = 0.0;
        switch (opt) {
        case OPT_EEPROM_IN: eeprom_in = optarg; break;
        case OPT_EEPROM_OUT: eeprom_out = optarg; break;
        case 'm': mcu = optarg; break;
        case 'l': link = optarg; break;
        case 'f':
            if (!parse_double(optarg, &v) || v < 1e3 || v > 1e9) return usage("bad -f (Hz)");
            freq = v;
            break;
        case 's':
            if (!parse_double(optarg, &v) || v < 0.0) return usage("bad -s (x real time, >= 0)");
            speed = v;
            break;
        case 'p':
            if (!parse_double(optarg, &v) || v <= 0.0) return usage("bad -p (s, > 0)");
            stats_period = v;
            break;
        case 'd':
            if (!parse_double(optarg, &v) || v < 0.0) return usage("bad -d (s, >= 0)");
            duration = v;
            break;
        default:
            return usage((optopt && strchr("mfspdl", optopt)) || optopt >= OPT_EEPROM_IN
                             ? "an option without its value"
                             : "unknown option");
        }
    }
    if (optind != argc - 1) return usage("one firmware ELF expected");
    const char *elf = argv[optind];
    if (access(elf, R_OK) != 0) {
        fprintf(stderr, "simavr_pty: cannot read %s (%s) - build it: make -C firmware avr-sim\n",
                elf, strerror(errno));
        return 2;
    }

    /* our lines on the real stdout; simavr's printf chatter to stderr */
    const int out_fd = dup(STDOUT_FILENO);
    FILE *out = out_fd >= 0 ? fdopen(out_fd, "w") : NULL;
    if (!out || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
        fprintf(stderr, "simavr_pty: cannot set up stdout (%s)\n", strerror(errno));
        return 2;
    }
    prctl(PR_SET_PDEATHSIG, SIGTERM); /* never outlive the test or script that started us */
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);

    h.avr = avr_make_mcu_by_name(mcu);
    if (!h.avr) {
        fprintf(stderr, "simavr_pty: simavr knows no MCU %s - use -m atmega2560\n", mcu);
        return 2;
    }
    avr_init(h.avr);
    h.avr->log = LOG_ERROR;
    /* the image is checked before the ELF is read (simavr's "Loaded" chatter) */
    const long eeprom_n = eeprom_in ? eeprom_read(eeprom_in) : 0;
    if (eeprom_n < 0) return 2;
    static elf_firmware_t fw;
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "simavr_pty: %s is not an AVR ELF simavr can load - rebuild it\n", elf);
        return 2;
    }
    fw.frequency = (uint32_t)freq;
    fw.vcc = fw.avcc = fw.aref = 5000; /* mV: the Mega's 5 V rail, AVcc the ADC's reference */
    avr_load_firmware(h.avr, &fw);
    h.avr->frequency = (uint32_t)freq;
    h.stats_addr = find_symbol(&fw, "rc_loop_stats");
    h.sign_addr = find_symbol(&fw, "rc_sign_store");
    if (eeprom_n > 0) eeprom_set(eeprom_n);
    board_attach(h.avr);

    uint32_t flags = 0;
    avr_ioctl(h.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO); /* binary, full speed */
    avr_ioctl(h.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    h.uart_in = avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            uart_xon_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            uart_xoff_hook, NULL);
    h.flow_on = 1;

    char name[128];
    struct termios raw;
    if (openpty(&h.master, &h.slave, name, NULL, NULL) != 0) {
        fprintf(stderr, "simavr_pty: openpty failed (%s)\n", strerror(errno));
        return 2;
    }
    tcgetattr(h.slave, &raw);
    cfmakeraw(&raw); /* a byte pipe, as a USB CDC device is */
    tcsetattr(h.slave, TCSANOW, &raw);
    fcntl(h.master, F_SETFL, fcntl(h.master, F_GETFL) | O_NONBLOCK);
    /* h.slave stays open: the pty never hangs up between two programs that use it */
    if (link) {
        char tmp[4096];
        snprintf(tmp, sizeof tmp, "%s.new", link);
        unlink(tmp);
        if (symlink(name, tmp) != 0 || rename(tmp, link) != 0) {
            fprintf(stderr, "simavr_pty: cannot link %s to %s (%s)\n", link, name, strerror(errno));
            return 2;
        }
    }
    fprintf(out,
            "SIMAVR_PTY {\"pty\": \"%s\", \"link\": %s%s%s, \"mcu\": \"%s\", \"f_cpu_hz\": %.0f, "
            "\"speed\": %g, \"elf\": \"%s\", \"tick_stats\": %s}\n",
            name, link ? "\"" : "", link ? link : "null", link ? "\"" : "", mcu, freq, speed, elf,
            h.stats_addr ? "true" : "false");
    fflush(out);

    const avr_cycle_count_t chunk = (avr_cycle_count_t)(freq / 1000.0); /* 1 ms of AVR time */
    const avr_cycle_count_t c0 = h.avr->cycle;
    const double t0 = wall_now();
    double wall_base = t0, sim_base = 0.0, slip_s = 0.0, next_stats = stats_period;
    uint64_t slips = 0;
    int rc = 0;
    const char *reason = "signal";
    while (!stop_requested) {
        const avr_cycle_count_t target = h.avr->cycle + chunk;
        int state = cpu_Running;
        while (h.avr->cycle < target) {
            state = avr_run(h.avr);
            if (state == cpu_Done || state == cpu_Crashed || state == cpu_Stopped) break;
        }
        if (state == cpu_Done || state == cpu_Crashed || state == cpu_Stopped) {
            fprintf(stderr, "simavr_pty: the AVR %s at %.3f s\n",
                    state == cpu_Crashed ? "crashed" : "stopped",
                    (double)(h.avr->cycle - c0) / freq);
            reason = state == cpu_Crashed ? "crashed" : "stopped";
            rc = 1;
            break;
        }
        pump_in();
        write_pty();
        const double sim_s = (double)(h.avr->cycle - c0) / freq;
        if (speed > 0.0) {
            const double due = wall_base + (sim_s - sim_base) / speed;
            const double now = wall_now();
            if (due > now) {
                wait_pty(due - now);
            } else {
                wait_pty(0.0);
                if (now - due > MAX_SLIP_S) { /* behind: slip, never burst */
                    slip_s += now - due;
                    slips++;
                    wall_base = now;
                    sim_base = sim_s;
                }
            }
        } else {
            wait_pty(0.0);
        }
        pump_in();
        if (sim_s >= next_stats) {
            next_stats += stats_period;
            print_stats(out, sim_s, wall_now() - t0, slips, slip_s, "period");
        }
        if (duration > 0.0 && sim_s >= duration) {
            reason = "duration";
            break;
        }
    }
    write_pty();
    print_stats(out, (double)(h.avr->cycle - c0) / freq, wall_now() - t0, slips, slip_s, reason);
    if (link) unlink(link);
    if (eeprom_out && eeprom_dump(eeprom_out) != 0) return 2;
    return rc;
}
