/* Test access to the C network core for tests/test_c_sync_core.py: sizes, counters, the event log and the
 * header-only pyfloat.h, so that ctypes needs no copy of the Network layout.  Compiled with the core,
 * never shipped. */
#include <string.h>

#include "network.h"
#include "pyfloat.h"

void probe_repr(double v, char *out) { py_repr(v, out, PY_REPR_SIZE); }
double probe_hypot(double a, double b) { return py_hypot(a, b); }
size_t probe_network_size(void) { return sizeof(Network); }
size_t probe_config_size(void) { return sizeof(NetworkConfig); }
int probe_n_flight(const Network *net) { return net->n_flight; }

void probe_counters(const Network *net, long long *out) {
    int i;
    for (i = 0; i < net->n; i++) {
        out[i] = (long long)net->tx[i];
        out[net->n + i] = (long long)net->rx[i];
        out[2 * net->n + i] = (long long)net->lost[i];
        out[3 * net->n + i] = (long long)net->next_tx[i];
    }
}

/* The pending events as event-log lines into out; forgets them.  Returns the count, -1 when out is short. */
int probe_drain(Network *net, char *out, size_t size) {
    size_t pos = 0;
    int k, count = net->n_events;
    out[0] = '\0';
    for (k = 0; k < count; k++) {
        char line[EVENT_LOG_LINE_SIZE];
        size_t len;
        event_log_line(&net->events[k], line);
        len = strlen(line);
        if (pos + len + 1 > size) {
            return -1;
        }
        memcpy(out + pos, line, len + 1);
        pos += len;
    }
    net->n_events = 0;
    return count;
}
