/* A stand-alone drive of the C network core for the sanitizer build of tests/test_c_sync_core.py.
 *
 *   network_drive CONFIG INPUTS
 * CONFIG: the bytes of one NetworkConfig (as ctypes lays it out for this compiler); INPUTS: doubles
 * n, t0, rho[n], steps, then per step t, xi[n], xi_dot[n], x[n], y[n], offsets[n].  Prints, per step, the
 * coupling and age (repr of each value) and the events of the step as event-log lines. */
#include <stdio.h>
#include <stdlib.h>

#include "network.h"
#include "pyfloat.h"

static double next(FILE *f) {
    double v;
    if (fread(&v, sizeof v, 1, f) != 1) {
        fprintf(stderr, "inputs: short file\n");
        exit(2);
    }
    return v;
}

int main(int argc, char **argv) {
    NetworkConfig config;
    Network *net = malloc(sizeof *net);
    double rho[NETWORK_MAX_N], xi[NETWORK_MAX_N], xi_dot[NETWORK_MAX_N], x[NETWORK_MAX_N], y[NETWORK_MAX_N];
    double offsets[NETWORK_MAX_N], zero[NETWORK_MAX_N] = {0.0}, Le[NETWORK_MAX_N], Le_dot[NETWORK_MAX_N], age[NETWORK_MAX_N];
    char msg[512], r[PY_REPR_SIZE], line[EVENT_LOG_LINE_SIZE];
    FILE *cf, *in;
    int n, i, k, e, steps;
    double t0;
    if (argc != 3 || !net || !(cf = fopen(argv[1], "rb")) || !(in = fopen(argv[2], "rb"))) {
        fprintf(stderr, "usage: network_drive CONFIG INPUTS\n");
        return 2;
    }
    if (fread(&config, sizeof config, 1, cf) != 1) {
        fprintf(stderr, "config: short file\n");
        return 2;
    }
    n = (int)next(in);
    t0 = next(in);
    for (i = 0; i < n; i++) rho[i] = next(in);
    steps = (int)next(in);
    if (network_init(net, &config, n, rho, t0, msg, sizeof msg)) {
        printf("error: %s\n", msg);
        return 1;
    }
    for (k = 0; k < steps; k++) {
        double t = next(in);
        for (i = 0; i < n; i++) xi[i] = next(in);
        for (i = 0; i < n; i++) xi_dot[i] = next(in);
        for (i = 0; i < n; i++) x[i] = next(in);
        for (i = 0; i < n; i++) y[i] = next(in);
        for (i = 0; i < n; i++) offsets[i] = next(in);
        if (network_deliver(net, t, msg, sizeof msg)) {
            printf("error: %s\n", msg);
            return 1;
        }
        network_coupling(net, t, xi, xi_dot, offsets, zero, Le, Le_dot);
        network_age(net, t, age);
        for (i = 0; i < n; i++) {
            py_repr(Le[i], r, sizeof r);
            printf("%s%s", i ? "," : "", r);
            py_repr(Le_dot[i], r, sizeof r);
            printf(",%s", r);
            py_repr(age[i], r, sizeof r);
            printf(",%s", r);
        }
        printf("\n");
        if (network_transmit(net, t, xi, xi_dot, x, y, msg, sizeof msg)) {
            printf("error: %s\n", msg);
            return 1;
        }
        for (e = 0; e < net->n_events; e++) {
            event_log_line(&net->events[e], line);
            fputs(line, stdout);
        }
        net->n_events = 0;
    }
    free(net);
    fclose(cf);
    fclose(in);
    return 0;
}
