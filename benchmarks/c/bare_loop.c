/* The floor of the bridge's timing on this machine: a 1 kHz loop in C that does nothing but
 * receive the virtual rig's camera stream (docs/protocol.md section 14) while it waits for
 * its next deadline. No FMU, no detection, no rig protocol: what it misses, the scheduler
 * and the network stack of the machine miss, and no bridge in any language can do better.
 *
 * usage: bare_loop HOST PORT SECONDS [FIFO_PRIORITY [LOW_LATENCY]]
 * FIFO_PRIORITY: the loop in SCHED_FIFO at this priority, as the bridge's --realtime-priority;
 * 0 or absent: the normal class. LOW_LATENCY 1: hold /dev/cpu_dma_latency at 0, as the bridge
 * prints one line: cycles=N misses=M p50_ms=.. p99_ms=.. max_ms=.. datagrams=D bytes=B
 * (a miss is a period longer than 1.5 times the nominal, as the bridge counts them)
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <fcntl.h>
#include <sched.h>
#include <unistd.h>
#include <time.h>

#define CYCLE_NS 1000000LL            /* the bridge's default rate, 1 kHz */
#define MISS_NS (3 * CYCLE_NS / 2)     /* a deadline miss, as the bridge counts it */
#define SUBSCRIBE_NS 500000000LL       /* the camera subscription is renewed this often (as the bridge) */
#define RECEIVE_BUFFER (4 << 20)       /* the kernel's receive buffer (as the bridge) */
#define TIMER_SLACK_NS 1000            /* as the bridge sets it */

static long long now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
    long long x = *(const long long *)a, y = *(const long long *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 4 || argc > 6) {
        fprintf(stderr, "usage: bare_loop HOST PORT SECONDS [FIFO_PRIORITY [LOW_LATENCY]]\n");
        return 2;
    }
    struct sockaddr_in peer = {0};
    peer.sin_family = AF_INET;
    peer.sin_port = htons((unsigned short)atoi(argv[2]));
    if (inet_pton(AF_INET, argv[1], &peer.sin_addr) != 1) {
        fprintf(stderr, "bare_loop: %s is not an IPv4 address\n", argv[1]);
        return 2;
    }
    double seconds = atof(argv[3]);
    long cycles = (long)(seconds * 1e9 / CYCLE_NS);
    if (cycles < 2) {
        fprintf(stderr, "bare_loop: SECONDS too short\n");
        return 2;
    }
    int sock = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
    int size = RECEIVE_BUFFER;
    setsockopt(sock, SOL_SOCKET, SO_RCVBUF, &size, sizeof size);
    prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0);
    if (argc == 6 && atoi(argv[5]) == 1) { /* the PM QoS request lasts as long as the file is open */
        int latency = 0, qos = open("/dev/cpu_dma_latency", O_WRONLY);
        if (qos < 0 || write(qos, &latency, sizeof latency) != sizeof latency) {
            perror("bare_loop: /dev/cpu_dma_latency");
            return 1;
        }
    }
    if (argc >= 5 && atoi(argv[4]) > 0) {
        struct sched_param param = {.sched_priority = atoi(argv[4])};
        if (sched_setscheduler(0, SCHED_FIFO, &param) != 0) {
            perror("bare_loop: sched_setscheduler");
            return 1;
        }
    }
    long long *periods = malloc(sizeof *periods * (size_t)cycles);
    static unsigned char buffer[65536];
    long long datagrams = 0, bytes = 0, last_subscribe = -SUBSCRIBE_NS;
    long long start = now_ns(), deadline = start, previous = start;
    for (long k = 0; k < cycles; ++k) {
        long long t = now_ns();
        periods[k] = t - previous;
        previous = t;
        if (t - last_subscribe > SUBSCRIBE_NS) {
            sendto(sock, "SUBSCRIBE", 9, 0, (struct sockaddr *)&peer, sizeof peer);
            last_subscribe = t;
        }
        deadline += CYCLE_NS;
        for (;;) { /* wait for the deadline, receiving whatever arrives meanwhile */
            long long remaining = deadline - now_ns();
            if (remaining <= 0)
                break;
            struct pollfd fd = {sock, POLLIN, 0};
            struct timespec timeout = {remaining / 1000000000LL, remaining % 1000000000LL};
            if (ppoll(&fd, 1, &timeout, NULL) > 0) {
                ssize_t n;
                while ((n = recv(sock, buffer, sizeof buffer, 0)) > 0) {
                    datagrams++;
                    bytes += n;
                }
            }
        }
        if (now_ns() - deadline > 50 * CYCLE_NS) /* far behind: start again from now, as the bridge */
            deadline = now_ns();
    }
    long misses = 0;
    for (long k = 1; k < cycles; ++k)
        misses += periods[k] > MISS_NS;
    qsort(periods + 1, (size_t)(cycles - 1), sizeof *periods, compare);
    long n = cycles - 1;
    printf("cycles=%ld misses=%ld p50_ms=%.3f p99_ms=%.3f max_ms=%.3f datagrams=%lld bytes=%lld\n", n, misses,
           periods[1 + n / 2] * 1e-6, periods[1 + (long)(0.99 * (n - 1))] * 1e-6, periods[n] * 1e-6, datagrams,
           bytes);
    free(periods);
    return 0;
}
