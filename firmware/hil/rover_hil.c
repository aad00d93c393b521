/* rover_hil: the host-built firmware as a HIL board behind its own CAN adapter.
 *
 * The adapter is an slcan (Lawicel) serial line: the plant's python-can `slcan` bus on one end
 * of a pseudo-terminal, this program on the other, acting as adapter, bus and board at once.
 * Every frame goes through the same HIL HAL (hil_board_*) a Mega with an MCP2515 would run.
 *
 *   rover_hil --pty [--plant-timeout-ms N] [--sysid N] [--watch-stdin]
 *       creates a pty, prints "pty /dev/pts/N" on stdout, serves until SIGTERM / SIGINT (or,
 *       with --watch-stdin, until stdin closes), then prints its counters as one JSON line.
 *   rover_hil --tty PATH ...   the same on an existing serial device or pty slave.
 */
#define _XOPEN_SOURCE 600
#define _DEFAULT_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "rover_hil_can.h"

static volatile sig_atomic_t g_stop = 0; /* the signal handler's flag: the only global */

static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

static uint32_t now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint32_t)((uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u);
}

/* Writes buf to the non-blocking line; 1 when the reader stopped reading (5 ms without room:
 * the rest is dropped, as a bus with nobody listening would), -1 on an error. */
static int write_all(int fd, const char *buf, size_t n) {
    while (n > 0) {
        const ssize_t w = write(fd, buf, n);
        if (w < 0) {
            if (errno == EINTR) continue;
            if (errno != EAGAIN) return -1;
            struct pollfd p = {fd, POLLOUT, 0};
            if (poll(&p, 1, 5) <= 0) return 1;
            continue;
        }
        buf += w;
        n -= (size_t)w;
    }
    return 0;
}

static int make_raw(int fd) {
    struct termios t;
    if (tcgetattr(fd, &t) != 0) return -1;
    cfmakeraw(&t);
    return tcsetattr(fd, TCSANOW, &t);
}

/* Sends what the board has queued; while the channel is closed (no slcan 'O' yet, or 'C')
 * the frames go nowhere, as on a bus the adapter is not listening to. */
static int flush_board(hil_board *b, int fd, int chan_open) {
    hil_frame out[32];
    char buf[32 * 24];
    uint16_t n;
    while ((n = hil_board_poll(b, now_us(), out, 32)) > 0) {
        if (!chan_open) continue;
        size_t len = 0;
        for (uint16_t k = 0; k < n; ++k) len += (size_t)hil_slcan_format(&out[k], buf + len);
        const int w = write_all(fd, buf, len);
        if (w < 0) return -1;
        if (w > 0) b->count.tx_dropped += n;
    }
    return 0;
}

static void print_counters(const hil_board *b) {
    const hil_counters *c = &b->count;
    printf("{\"frames_rx\": %lu, \"frames_bad\": %lu, \"frames_late\": %lu, \"frames_lost\": %lu, "
           "\"sets_ok\": %lu, \"ticks_missed\": %lu, \"plant_lost_events\": %lu, "
           "\"overruns\": %lu, \"tx_dropped\": %lu, \"mode\": %u}\n",
           (unsigned long)c->frames_rx, (unsigned long)c->frames_bad,
           (unsigned long)c->frames_late, (unsigned long)c->frames_lost,
           (unsigned long)c->sets_ok, (unsigned long)c->ticks_missed,
           (unsigned long)c->plant_lost_events, (unsigned long)c->overruns,
           (unsigned long)c->tx_dropped, (unsigned)b->core.mode);
    fflush(stdout);
}

static int usage(const char *why) {
    fprintf(stderr,
            "rover_hil: %s\nusage: rover_hil (--pty | --tty PATH) [--plant-timeout-ms N] "
            "[--sysid N] [--watch-stdin]\n",
            why);
    return 2;
}

int main(int argc, char **argv) {
    const char *tty = NULL;
    int use_pty = 0, watch_stdin = 0;
    long timeout_ms = 30, sysid = 1;
    for (int i = 1; i < argc; ++i) {
        char *end = NULL;
        if (strcmp(argv[i], "--pty") == 0) {
            use_pty = 1;
        } else if (strcmp(argv[i], "--watch-stdin") == 0) {
            watch_stdin = 1;
        } else if (strcmp(argv[i], "--tty") == 0 && i + 1 < argc) {
            tty = argv[++i];
        } else if (strcmp(argv[i], "--plant-timeout-ms") == 0 && i + 1 < argc) {
            timeout_ms = strtol(argv[++i], &end, 10);
            if (*end != '\0' || timeout_ms < 10 || timeout_ms > 60000)
                return usage("--plant-timeout-ms must be an integer 10..60000 (ms)");
        } else if (strcmp(argv[i], "--sysid") == 0 && i + 1 < argc) {
            sysid = strtol(argv[++i], &end, 10);
            if (*end != '\0' || sysid < 1 || sysid > 255)
                return usage("--sysid must be an integer 1..255");
        } else {
            return usage("unknown or incomplete argument");
        }
    }
    if (use_pty == (tty != NULL)) return usage("give exactly one of --pty and --tty PATH");

    int fd, slave = -1;
    if (use_pty) {
        fd = posix_openpt(O_RDWR | O_NOCTTY);
        if (fd < 0 || grantpt(fd) != 0 || unlockpt(fd) != 0) {
            perror("rover_hil: posix_openpt");
            return 1;
        }
        const char *name = ptsname(fd);
        /* Keep the slave open (raw, no echo) so the plant can come and go without a hang-up. */
        slave = name ? open(name, O_RDWR | O_NOCTTY) : -1;
        if (slave < 0 || make_raw(slave) != 0) {
            perror("rover_hil: pty slave");
            return 1;
        }
        printf("pty %s\n", name);
        fflush(stdout);
    } else {
        fd = open(tty, O_RDWR | O_NOCTTY);
        if (fd < 0) {
            fprintf(stderr, "rover_hil: cannot open %s: %s\n", tty, strerror(errno));
            return 1;
        }
        if (isatty(fd)) make_raw(fd);
    }

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);

    static hil_board board; /* about 3 KB: off the stack */
    rc_params p;
    rc_params_default(&p);
    if (hil_board_init(&board, &p, (uint8_t)sysid, 1, (uint32_t)timeout_ms * 1000u, now_us()) != 0) {
        fprintf(stderr, "rover_hil: the core refused its parameters\n");
        return 1;
    }

    if (fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK) != 0) {
        perror("rover_hil: O_NONBLOCK");
        return 1;
    }
    char line[64];
    int len = 0, overlong = 0, chan_open = 0;
    char rx[4096];
    while (!g_stop) {
        struct pollfd pfd[2] = {{fd, POLLIN, 0}, {STDIN_FILENO, POLLIN, 0}};
        const int r = poll(pfd, watch_stdin ? 2 : 1, 2);
        if (r < 0 && errno != EINTR) break;
        if (watch_stdin && (pfd[1].revents & (POLLIN | POLLHUP))) {
            char junk[64];
            if (read(STDIN_FILENO, junk, sizeof junk) <= 0) break;
        }
        if (r > 0 && (pfd[0].revents & POLLIN)) {
            const ssize_t n = read(fd, rx, sizeof rx);
            if (n < 0 && errno != EINTR && errno != EAGAIN) break;
            for (ssize_t k = 0; k < n; ++k) {
                const char ch = rx[k];
                if (ch == '\n') continue;
                if (ch != '\r') {
                    if (len < (int)sizeof line) {
                        line[len++] = ch;
                    } else {
                        overlong = 1;
                    }
                    continue;
                }
                hil_frame f;
                const int kind = overlong ? -1 : hil_slcan_parse(line, len, &f);
                const int cmd_len = len;
                len = 0;
                overlong = 0;
                if (kind == 0) {
                    if (cmd_len > 0 && (line[0] == 'O' || line[0] == 'L')) chan_open = 1;
                    if (cmd_len > 0 && line[0] == 'C') chan_open = 0;
                    if (write_all(fd, "\r", 1) < 0) g_stop = 1; /* command: OK */
                } else if (kind < 0) {
                    board.count.frames_bad++;
                    if (write_all(fd, "\a", 1) < 0) g_stop = 1;
                } else {
                    const uint32_t t0 = now_us();
                    if (hil_board_rx(&board, &f, t0) && now_us() - t0 > board.tick_us)
                        board.count.overruns++;
                }
                if (flush_board(&board, fd, chan_open) != 0) g_stop = 1;
            }
        }
        if (flush_board(&board, fd, chan_open) != 0) break;
    }
    print_counters(&board);
    if (slave >= 0) close(slave);
    close(fd);
    return 0;
}
