/* The C twin of src/auvsync_core/network.py: the same functions in the same order of operations, so that
 * the event log, the counters and the coupling terms agree bit for bit with the Python on one machine. */
#include "network.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "consensus.h"
#include "pyfloat.h"
#include "splitmix.h"

static const char *const MAC_NAMES = "['ideal', 'periodic', 'tdma']";
static const char *const ESTIMATOR_NAMES = "['hold', 'predict']";
static const char *const LOSS_NAMES = "['none', 'bernoulli', 'gilbert_elliott', 'range']";

/* --- configuration -------------------------------------------------------------------------------- */

static double tx_duration(const NetworkConfig *c) { return 8.0 * (double)c->payload_bytes / c->bit_rate; }

static int fail(char *msg, size_t size, const char *name, const char *text, double v) {
    char r[PY_REPR_SIZE];
    py_repr(v, r, sizeof r);
    snprintf(msg, size, "%s: %s, got %s", name, text, r);
    return -1;
}

static int loss_check(const NetLoss *loss, char *msg, size_t size) {
    static const char *const names[] = {"loss.p", "loss.p_gb", "loss.p_bg", "loss.loss_good", "loss.loss_bad", "loss.p_at_range_max"};
    const double values[] = {loss->p, loss->p_gb, loss->p_bg, loss->loss_good, loss->loss_bad, loss->p_at_range_max};
    int k;
    if (loss->model < 0 || loss->model >= LOSS_COUNT) {
        snprintf(msg, size, "loss.model: must be one of %s, got %d", LOSS_NAMES, loss->model);
        return -1;
    }
    for (k = 0; k < 6; k++) {
        if (!(0.0 <= values[k] && values[k] <= 1.0)) {
            return fail(msg, size, names[k], "a probability must lie in [0, 1]", values[k]);
        }
    }
    if (!(loss->range_max > 0.0 && isfinite(loss->range_max))) {
        return fail(msg, size, "loss.range_max", "must be a finite distance > 0 m", loss->range_max);
    }
    return 0;
}

static int trigger_check(const NetworkConfig *c, char *msg, size_t size) {
    static const char *const names[] = {"trigger.c0", "trigger.c1", "trigger.alpha"};
    const double values[] = {c->c0, c->c1, c->alpha};
    int k;
    for (k = 0; k < 3; k++) {
        if (!(values[k] >= 0.0 && isfinite(values[k]))) {
            return fail(msg, size, names[k], "must be finite and >= 0", values[k]);
        }
    }
    if (c->c0 + c->c1 <= 0.0) {
        snprintf(msg, size, "trigger: c0 + c1 must be > 0 (a zero threshold sends at every opportunity; leave the trigger out instead)");
        return -1;
    }
    return 0;
}

int network_check(const NetworkConfig *c, int n, char *msg, size_t size) {
    static const char *const positive[] = {"period", "slot", "bit_rate", "sound_speed", "xi_range", "xi_dot_range"};
    static const char *const non_negative[] = {"guard", "extra_delay", "topology_period"};
    const double pos[] = {c->period, c->slot, c->bit_rate, c->sound_speed, c->xi_range, c->xi_dot_range};
    const double nonneg[] = {c->guard, c->extra_delay, c->topology_period};
    char a[PY_REPR_SIZE], b[PY_REPR_SIZE];
    double T;
    int k;
    if (c->mac < 0 || c->mac >= MAC_COUNT) {
        snprintf(msg, size, "mac: must be one of %s, got %d", MAC_NAMES, c->mac);
        return -1;
    }
    if (c->estimator < 0 || c->estimator >= ESTIMATOR_COUNT) {
        snprintf(msg, size, "estimator: must be one of %s, got %d", ESTIMATOR_NAMES, c->estimator);
        return -1;
    }
    for (k = 0; k < 6; k++) {
        if (!(pos[k] > 0.0 && isfinite(pos[k]))) {
            return fail(msg, size, positive[k], "must be finite and > 0", pos[k]);
        }
    }
    for (k = 0; k < 3; k++) {
        if (!(nonneg[k] >= 0.0 && isfinite(nonneg[k]))) {
            return fail(msg, size, non_negative[k], "must be finite and >= 0", nonneg[k]);
        }
    }
    if (!(1 <= c->payload_bytes && c->payload_bytes <= NETWORK_SEED_MAX)) {
        snprintf(msg, size, "payload_bytes: must be an integer in 1..%lld (a 32-bit FMI Integer), got %lld", NETWORK_SEED_MAX,
                 (long long)c->payload_bytes);
        return -1;
    }
    if (!(0 <= c->bits && c->bits <= 52)) {
        snprintf(msg, size, "bits: must be an integer in 0..52 (0: no quantisation), got %lld", (long long)c->bits);
        return -1;
    }
    if (!(0 <= c->seed && c->seed <= NETWORK_SEED_MAX)) {
        snprintf(msg, size, "seed: must be an integer in 0..%lld (the sync FMU holds it in a 32-bit FMI Integer), got %lld",
                 NETWORK_SEED_MAX, (long long)c->seed);
        return -1;
    }
    if (loss_check(&c->loss, msg, size)) {
        return -1;
    }
    if (c->has_trigger) {
        if (trigger_check(c, msg, size)) {
            return -1;
        }
        if (c->mac == MAC_IDEAL) {
            snprintf(msg, size, "trigger: event-triggered broadcasting needs mac = \"periodic\" or \"tdma\" (the opportunities to send)");
            return -1;
        }
    }
    T = tx_duration(c);
    if (c->mac == MAC_PERIODIC && T > c->period) {
        snprintf(msg, size, "period: %g s is shorter than one packet (%lld B at %g bit/s take %g s)", c->period, (long long)c->payload_bytes,
                 c->bit_rate, T);
        return -1;
    }
    if (c->mac == MAC_TDMA && T + c->guard > c->slot) {
        snprintf(msg, size, "slot: %g s cannot hold one packet (%lld B at %g bit/s take %g s) plus the guard of %g s", c->slot,
                 (long long)c->payload_bytes, c->bit_rate, T, c->guard);
        return -1;
    }
    if (c->has_phases) {
        for (k = 0; k < n; k++) {
            if (!(0.0 <= c->phases[k] && c->phases[k] < c->period)) {
                py_repr(c->phases[k], a, sizeof a);
                snprintf(msg, size, "phases[%d]: must lie in [0, period = %g) s, got %s", k, c->period, a);
                return -1;
            }
        }
    }
    if (c->n_links < 0 || c->n_links > NETWORK_MAX_LINKS) {
        snprintf(msg, size, "links: %d links, but the network holds at most %d", c->n_links, NETWORK_MAX_LINKS);
        return -1;
    }
    for (k = 0; k < c->n_links; k++) {
        const Link *lk = &c->links[k];
        if (!(0 <= lk->i && lk->i < n && 0 <= lk->j && lk->j < n) || lk->i == lk->j) {
            snprintf(msg, size, "links[%d]: vehicles %d and %d must be two different vehicles of 1..%d", k, lk->i + 1, lk->j + 1, n);
            return -1;
        }
        if (!(lk->w > 0.0 && isfinite(lk->w))) {
            py_repr(lk->w, a, sizeof a);
            snprintf(msg, size, "links[%d]: weight must be finite and > 0, got %s", k, a);
            return -1;
        }
        if (!(lk->t_off > lk->t_on)) {
            py_repr(lk->t_off, a, sizeof a);
            py_repr(lk->t_on, b, sizeof b);
            snprintf(msg, size, "links[%d]: t_off (%s) must be after t_on (%s)", k, a, b);
            return -1;
        }
    }
    return check_connectivity(n, c->links, c->n_links, c->topology_period, msg, size);
}

int check_connectivity(int n, const Link *links, int n_links, double topology_period, char *msg, size_t size) {
    Edge usable[NETWORK_MAX_LINKS];
    int parent[NETWORK_MAX_N], root[NETWORK_MAX_N];
    char what[96], parts[8 * NETWORK_MAX_N + 8];
    size_t count = 0;
    int k;
    if (topology_period > 0.0) {
        for (k = 0; k < n_links; k++) {
            if (links[k].t_on < topology_period) {
                usable[count].i = links[k].i, usable[count].j = links[k].j, usable[count].w = links[k].w, count++;
            }
        }
        snprintf(what, sizeof what, "the union of the graphs over one topology period (%g s)", topology_period);
    } else {
        /* max() over the list [t_on ...] + [t_off < NEVER ...] + [0.0], in that order */
        double last = n_links > 0 ? links[0].t_on : 0.0;
        for (k = 1; k < n_links; k++) {
            last = py_max(last, links[k].t_on);
        }
        for (k = 0; k < n_links; k++) {
            if (links[k].t_off < NETWORK_NEVER) {
                last = py_max(last, links[k].t_off);
            }
        }
        last = py_max(last, 0.0);
        for (k = 0; k < n_links; k++) {
            if (links[k].t_on <= last && last < links[k].t_off) {
                usable[count].i = links[k].i, usable[count].j = links[k].j, usable[count].w = links[k].w, count++;
            }
        }
        snprintf(what, sizeof what, "the graph from the last switch (t = %g s) on", last);
    }
    if (components(n, usable, count, parent, root) > 1) {
        components_text(n, root, parts, sizeof parts);
        snprintf(msg, size, "topology: %s is not connected; its components are %s", what, parts);
        return -1;
    }
    return 0;
}

/* --- random streams, quantisation, distance -------------------------------------------------------- */

uint64_t link_seed(uint64_t seed, int sender, int receiver) {
    uint64_t z = seed * UINT64_C(0x100000001B3) + 1u;
    const int ks[2] = {sender, receiver};
    int k;
    for (k = 0; k < 2; k++) {
        uint64_t state = z ^ ((uint64_t)ks[k] * UINT64_C(0x9E3779B1));
        z = splitmix_next64(&state);
    }
    return z;
}

double quantise(double v, double span, int64_t bits) {
    double step;
    if (bits == 0) {
        return v;
    }
    step = 2.0 * span / (double)((uint64_t)1 << bits);
    /* round() returns an int: a zero has no sign (rint(-0.3) is -0.0; + 0.0 makes it 0.0) */
    return py_max(-span, py_min(span, (rint(v / step) + 0.0) * step));
}

/* --- state ----------------------------------------------------------------------------------------- */

/* The parts of a Network that follow from its configuration (no check). */
static void configure(Network *net, const NetworkConfig *c, int n, const double *rho, double t0) {
    int i, k, m;
    net->config = *c;
    net->n = n;
    for (i = 0; i < n; i++) {
        net->rho[i] = rho[i];
    }
    net->t0 = t0;
    net->ideal = c->mac == MAC_IDEAL;
    net->T = tx_duration(c);
    /* sorted({t_on} | {t_off < NEVER}) */
    net->n_switches = 0;
    for (k = 0; k < 2 * c->n_links; k++) {
        const Link *lk = &c->links[k / 2];
        double s = k % 2 ? lk->t_off : lk->t_on;
        int seen = 0;
        if (k % 2 && !(s < NETWORK_NEVER)) {
            continue;
        }
        for (m = 0; m < net->n_switches; m++) {
            seen |= net->switches[m] == s;
        }
        if (!seen) {
            net->switches[net->n_switches++] = s;
        }
    }
    for (k = 1; k < net->n_switches; k++) { /* insertion sort */
        double s = net->switches[k];
        for (m = k; m > 0 && net->switches[m - 1] > s; m--) {
            net->switches[m] = net->switches[m - 1];
        }
        net->switches[m] = s;
    }
}

static int check_size(int n, char *msg, size_t size) {
    if (n < 1 || n > NETWORK_MAX_N) {
        snprintf(msg, size, "vehicles: %d, but the network holds 1..%d (NETWORK_MAX_N)", n, NETWORK_MAX_N);
        return -1;
    }
    return 0;
}

int network_init(Network *net, const NetworkConfig *c, int n, const double *rho, double t0, char *msg, size_t size) {
    if (check_size(n, msg, size) || network_check(c, n, msg, size)) {
        return -1;
    }
    memset(net, 0, sizeof *net);
    configure(net, c, n, rho, t0);
    network_reset(net);
    return 0;
}

int network_reconfigure(Network *net, const NetworkConfig *c, int n, const double *rho, double t0, char *msg, size_t size) {
    if (check_size(n, msg, size) || network_check(c, n, msg, size)) {
        return -1;
    }
    configure(net, c, n, rho, t0);
    net->n_events = 0;
    return 0;
}

void network_reset(Network *net) {
    int i;
    memset(net->next_tx, 0, sizeof net->next_tx);
    for (i = 0; i < NETWORK_MAX_N; i++) {
        net->busy[i][0] = -NETWORK_NEVER;
        net->busy[i][1] = -NETWORK_NEVER;
    }
    memset(net->sent, 0, sizeof net->sent);
    memset(net->known, 0, sizeof net->known);
    net->n_flight = 0;
    memset(net->tx, 0, sizeof net->tx);
    memset(net->rx, 0, sizeof net->rx);
    memset(net->lost, 0, sizeof net->lost);
    memset(net->has_rng, 0, sizeof net->has_rng);
    memset(net->rng, 0, sizeof net->rng);
    memset(net->bad, 0, sizeof net->bad);
    net->n_events = 0;
}

/* --- topology ------------------------------------------------------------------------------------- */

static void add_neighbour(Network *net, int i, int j, double w) {
    int slot = net->nbr_start[i] + net->nbr_count[i]++;
    net->nbr[slot] = j;
    net->nbr_w[slot] = w;
}

void network_neighbours(Network *net, double t) {
    const NetworkConfig *c = &net->config;
    double P = c->topology_period;
    double tau = P > 0.0 ? fmod(t, P) : t;
    int k, start;
    if (P > 0.0 && tau < 0.0) {
        tau += P;
    }
    /* (the Python caches this by the interval between switches; the result is the same) */
    /* one pass counts each vehicle's usable links, the next fills them in the Python's order */
    for (k = 0; k < net->n; k++) {
        net->nbr_count[k] = 0;
    }
    for (k = 0; k < c->n_links; k++) {
        const Link *lk = &c->links[k];
        if (lk->t_on <= tau + NETWORK_EPS && tau + NETWORK_EPS < lk->t_off) {
            net->nbr_count[lk->i]++;
            net->nbr_count[lk->j]++;
        }
    }
    for (k = 0, start = 0; k < net->n; k++) {
        net->nbr_start[k] = start;
        start += net->nbr_count[k];
        net->nbr_count[k] = 0;
    }
    for (k = 0; k < c->n_links; k++) {
        const Link *lk = &c->links[k];
        if (lk->t_on <= tau + NETWORK_EPS && tau + NETWORK_EPS < lk->t_off) {
            add_neighbour(net, lk->i, lk->j, lk->w);
            add_neighbour(net, lk->j, lk->i, lk->w);
        }
    }
}

/* --- schedule ------------------------------------------------------------------------------------- */

double network_opportunity(const Network *net, int i, int64_t m) {
    const NetworkConfig *c = &net->config;
    if (c->mac == MAC_PERIODIC) {
        double phase = c->has_phases ? c->phases[i] : (double)i * c->period / (double)net->n;
        return net->t0 + phase + (double)m * c->period;
    }
    return net->t0 + (double)(m * net->n + i) * c->slot;
}

static void earliest(double x, double t, double *best, int *found) {
    if (x > t + NETWORK_EPS && (!*found || x < *best)) {
        *best = x;
        *found = 1;
    }
}

double network_next_event(const Network *net, double t) {
    double P = net->config.topology_period, best = NETWORK_NEVER;
    int found = 0, i, k;
    if (!net->ideal) {
        for (i = 0; i < net->n; i++) {
            earliest(network_opportunity(net, i, net->next_tx[i]), t, &best, &found);
        }
        for (k = 0; k < net->n_flight; k++) {
            earliest(net->flight[k].t_arrive, t, &best, &found);
        }
    }
    if (net->n_switches) {
        if (P > 0.0) {
            double tau = fmod(t, P), base;
            int cycle;
            if (tau < 0.0) {
                tau += P;
            }
            base = t - tau;
            for (cycle = 0; cycle < 2; cycle++) {
                for (k = 0; k < net->n_switches; k++) {
                    earliest(base + (cycle ? P : 0.0) + net->switches[k], t, &best, &found);
                }
            }
        } else {
            for (k = 0; k < net->n_switches; k++) {
                earliest(net->switches[k], t, &best, &found);
            }
        }
    }
    return found ? best : NETWORK_NEVER;
}

/* --- the exchange --------------------------------------------------------------------------------- */

static int log_event(Network *net, double t, int kind, int sender, int receiver, double stamp, char *msg, size_t size) {
    NetEvent *e;
    char r[PY_REPR_SIZE];
    if (net->n_events >= NETWORK_MAX_EVENTS) {
        py_repr(t, r, sizeof r);
        snprintf(msg, size, "network events: more than %d between two drains at t = %s (capacity 33 N for N = %d)",
                 NETWORK_MAX_EVENTS, r, NETWORK_MAX_N);
        return -1;
    }
    e = &net->events[net->n_events++];
    e->t = t, e->kind = kind, e->sender = sender, e->receiver = receiver, e->stamp = stamp;
    return 0;
}

/* the order of sorted(due, key=(t_arrive, sender, receiver)): a stable sort */
static int due_before(const Flight *a, const Flight *b) {
    if (a->t_arrive != b->t_arrive) {
        return a->t_arrive < b->t_arrive;
    }
    if (a->sender != b->sender) {
        return a->sender < b->sender;
    }
    return a->receiver < b->receiver;
}

int network_deliver(Network *net, double t, char *msg, size_t size) {
    int k, m, n_due = 0, kept = 0;
    for (k = 0; k < net->n_flight; k++) {
        if (net->flight[k].t_arrive <= t + NETWORK_EPS) {
            net->due[n_due++] = net->flight[k];
        } else {
            net->flight[kept++] = net->flight[k];
        }
    }
    if (!n_due) {
        return 0;
    }
    net->n_flight = kept;
    for (k = 1; k < n_due; k++) { /* insertion sort: stable */
        Flight p = net->due[k];
        for (m = k; m > 0 && due_before(&p, &net->due[m - 1]); m--) {
            net->due[m] = net->due[m - 1];
        }
        net->due[m] = p;
    }
    for (k = 0; k < n_due; k++) {
        const Flight *p = &net->due[k];
        if (p->status == PACKET_OK) {
            Packet *have = &net->known[p->receiver][p->sender];
            if (!have->has || p->stamp > have->stamp) {
                have->has = 1, have->stamp = p->stamp, have->xi = p->xi, have->xi_dot = p->xi_dot;
            }
            net->rx[p->receiver] += 1;
            if (log_event(net, p->t_arrive, EVENT_DELIVERED, p->sender, p->receiver, p->stamp, msg, size)) {
                return -1;
            }
        } else {
            net->lost[p->receiver] += 1;
            if (log_event(net, p->t_arrive, p->status, p->sender, p->receiver, p->stamp, msg, size)) {
                return -1;
            }
        }
    }
    return 0;
}

void network_estimate(const Network *net, const Packet *packet, double t, double *xi, double *xi_dot) {
    if (net->config.estimator == ESTIMATOR_PREDICT) {
        *xi = packet->xi + packet->xi_dot * (t - packet->stamp);
        *xi_dot = packet->xi_dot;
        return;
    }
    *xi = packet->xi;
    *xi_dot = 0.0;
}

/* True when the channel delivers this packet (one draw per packet and link): _channel. */
static int channel(Network *net, int sender, int receiver, double d) {
    const NetLoss *loss = &net->config.loss;
    uint64_t state;
    double u, p;
    if (loss->model == LOSS_NONE) {
        return 1;
    }
    state = net->has_rng[sender][receiver] ? net->rng[sender][receiver] : link_seed((uint64_t)net->config.seed, sender, receiver);
    if (loss->model == LOSS_GILBERT_ELLIOTT) {
        int bad = net->bad[sender][receiver];
        u = splitmix_next(&state);
        bad = bad ? (u < loss->p_bg ? 0 : 1) : (u < loss->p_gb ? 1 : 0);
        net->bad[sender][receiver] = bad;
        p = bad ? loss->loss_bad : loss->loss_good;
    } else if (loss->model == LOSS_BERNOULLI) {
        p = loss->p;
    } else {
        p = d > loss->range_max ? 1.0 : loss->p_at_range_max * pow(d / loss->range_max, 4.0);
    }
    u = splitmix_next(&state);
    net->rng[sender][receiver] = state;
    net->has_rng[sender][receiver] = 1;
    return u >= p;
}

static int send(Network *net, int i, double t, double xi_i, double xi_dot_i, const double *x, const double *y, char *msg, size_t size) {
    const NetworkConfig *c = &net->config;
    double T = net->T;
    Packet packet;
    int k, m;
    packet.has = 1;
    packet.stamp = t;
    packet.xi = quantise(xi_i, c->xi_range, c->bits);
    packet.xi_dot = quantise(xi_dot_i, c->xi_dot_range, c->bits);
    net->sent[i] = packet;
    net->tx[i] += 1;
    net->busy[i][0] = t;
    net->busy[i][1] = t + T;
    if (log_event(net, t, EVENT_SENT, i, -1, t, msg, size)) {
        return -1;
    }
    /* half-duplex: what i was receiving meanwhile is lost */
    for (m = 0; m < net->n_flight; m++) {
        Flight *p = &net->flight[m];
        if (p->receiver == i && p->status == PACKET_OK && p->t_rx_start < t + T && p->t_arrive > t) {
            p->status = PACKET_LOST_HALF_DUPLEX;
        }
    }
    for (k = 0; k < net->nbr_count[i]; k++) {
        int j = net->nbr[net->nbr_start[i] + k];
        double d = py_hypot(x[i] - x[j], y[i] - y[j]);
        double t_arr = t + T + d / c->sound_speed + c->extra_delay;
        double t_start = t_arr - T;
        int status = channel(net, i, j, d) ? PACKET_OK : PACKET_LOST_CHANNEL;
        Flight *f;
        if (status == PACKET_OK && net->busy[j][0] < t_arr && net->busy[j][1] > t_start) {
            status = PACKET_LOST_HALF_DUPLEX;
        }
        for (m = 0; m < net->n_flight; m++) {
            Flight *p = &net->flight[m];
            if (p->receiver == j && p->t_rx_start < t_arr && p->t_arrive > t_start) {
                if (p->status == PACKET_OK) {
                    p->status = PACKET_LOST_COLLISION;
                }
                if (status == PACKET_OK) {
                    status = PACKET_LOST_COLLISION;
                }
            }
        }
        if (net->n_flight >= NETWORK_MAX_FLIGHT) {
            char r[PY_REPR_SIZE];
            py_repr(t, r, sizeof r);
            snprintf(msg, size, "network packets in flight: more than %d at t = %s (capacity 32 N for N = %d)", NETWORK_MAX_FLIGHT, r,
                     NETWORK_MAX_N);
            return -1;
        }
        f = &net->flight[net->n_flight++];
        f->t_arrive = t_arr, f->t_rx_start = t_start, f->sender = i, f->receiver = j;
        f->stamp = packet.stamp, f->xi = packet.xi, f->xi_dot = packet.xi_dot, f->status = status;
    }
    return 0;
}

int network_transmit(Network *net, double t, const double *xi, const double *xi_dot, const double *x, const double *y,
                     char *msg, size_t size) {
    const NetworkConfig *c = &net->config;
    int i;
    if (net->ideal) {
        return 0;
    }
    network_neighbours(net, t);
    for (i = 0; i < net->n; i++) {
        if (network_opportunity(net, i, net->next_tx[i]) > t + NETWORK_EPS) {
            continue;
        }
        while (network_opportunity(net, i, net->next_tx[i]) <= t + NETWORK_EPS) { /* a long step skips opportunities */
            net->next_tx[i] += 1;
        }
        if (c->has_trigger && net->sent[i].has) {
            double predicted, rate;
            network_estimate(net, &net->sent[i], t, &predicted, &rate);
            if (fabs(predicted - xi[i]) / net->rho[i] <= c->c0 + c->c1 * exp(-c->alpha * (t - net->t0))) {
                continue;
            }
        }
        if (send(net, i, t, xi[i], xi_dot[i], x, y, msg, size)) {
            return -1;
        }
    }
    return 0;
}

/* --- what each vehicle knows ---------------------------------------------------------------------- */

void network_coupling(Network *net, double t, const double *xi, const double *xi_dot, const double *offsets,
                      const double *offsets_dot, double *Le, double *Le_dot) {
    double e[NETWORK_MAX_N], e_dot[NETWORK_MAX_N];
    const double *rho = net->rho;
    int i, k;
    network_neighbours(net, t);
    for (k = 0; k < net->n; k++) {
        e[k] = xi[k] / rho[k] - offsets[k];
    }
    for (k = 0; k < net->n; k++) {
        e_dot[k] = xi_dot[k] / rho[k] - offsets_dot[k];
    }
    for (i = 0; i < net->n; i++) {
        double s = 0.0, s_dot = 0.0;
        for (k = 0; k < net->nbr_count[i]; k++) {
            int j = net->nbr[net->nbr_start[i] + k];
            double w = net->nbr_w[net->nbr_start[i] + k];
            if (net->ideal) {
                s += w * (e[i] - e[j]);
                s_dot += w * (e_dot[i] - e_dot[j]);
            } else {
                double xj, xj_dot;
                if (!net->known[i][j].has) {
                    continue;
                }
                network_estimate(net, &net->known[i][j], t, &xj, &xj_dot);
                s += w * (e[i] - (xj / rho[j] - offsets[j]));
                s_dot += w * (e_dot[i] - (xj_dot / rho[j] - offsets_dot[j]));
            }
        }
        Le[i] = s;
        Le_dot[i] = s_dot;
    }
}

void network_age(Network *net, double t, double *out) {
    int i, k;
    if (net->ideal) {
        for (i = 0; i < net->n; i++) {
            out[i] = 0.0;
        }
        return;
    }
    network_neighbours(net, t);
    for (i = 0; i < net->n; i++) {
        double oldest = 0.0;
        for (k = 0; k < net->nbr_count[i]; k++) {
            int j = net->nbr[net->nbr_start[i] + k];
            double a = net->known[i][j].has ? t - net->known[i][j].stamp : t - net->t0;
            oldest = k == 0 ? a : py_max(oldest, a);
        }
        out[i] = oldest;
    }
}

void event_log_line(const NetEvent *e, char *out) {
    static const char *const kinds[] = {"ok", "lost_channel", "lost_half_duplex", "lost_collision", "delivered", "sent"};
    char t[PY_REPR_SIZE], stamp[PY_REPR_SIZE], receiver[16] = "";
    py_repr(e->t, t, sizeof t);
    py_repr(e->stamp, stamp, sizeof stamp);
    if (e->receiver >= 0) {
        snprintf(receiver, sizeof receiver, "%d", e->receiver + 1);
    }
    snprintf(out, EVENT_LOG_LINE_SIZE, "%s,%s,%d,%s,%s\n", t, kinds[e->kind], e->sender + 1, receiver, stamp);
}
