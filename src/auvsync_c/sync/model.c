/* Synchronisation FMU: decentralised speed adaptation, eqs. (19)-(21) of Xiang et al. (2012), over a network.
 *
 * The hooks of the C twin of src/sync_fmu/slave.py, hook for hook (the Python file describes the variables):
 * the parameters become a NetworkConfig (_config), checked with the Python's messages (_configure); the
 * outputs are refreshed lazily from the inputs and what each vehicle received (_refresh); a step delivers,
 * then starts the broadcasts due and appends their events to the event log (do_step, _write_events). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "consensus.h"
#include "diagnose.h"
#include "model.h"
#include "network.h"
#include "pyfloat.h"

#define MESSAGE 1024
#define N SYNC_N

static const char *const MAC_CHOICES = "0 (ideal), 1 (periodic), 2 (tdma)";
static const char *const LOSS_CHOICES = "0 (none), 1 (bernoulli), 2 (gilbert_elliott), 3 (range)";
static const char *const ESTIMATOR_CHOICES = "0 (hold), 1 (predict)";

static int choice(ModelInstance *m, const char *name, int32_t k, int count, const char *options, int *out) {
    if (!(0 <= k && k < count)) {
        model_error(m, "%s = %d: must be one of %s", name, (int)k, options);
        return -1;
    }
    *out = (int)k;
    return 0;
}

/* the links of the edge list, sorted by (i, j, t_on) as the Python sorts them (stable) */
static int links_of(ModelInstance *m, NetworkConfig *c) {
    const ModelVariables *v = &m->v;
    int k, q;
    c->n_links = 0;
    for (k = 0; k < MODEL_LEN_link_i; k++) {
        int i = v->link_i[k], j = v->link_j[k];
        Link lk;
        if (i == 0 && j == 0) {
            continue;
        }
        if (!(1 <= i && i <= MODEL_N_VEHICLES && 1 <= j && j <= MODEL_N_VEHICLES) || i == j) {
            model_error(m, "link_%d_i, link_%d_j = %d, %d: an edge joins two different vehicles of 1..%d", k + 1, k + 1, i, j,
                        MODEL_N_VEHICLES);
            return -1;
        }
        if (c->n_links >= NETWORK_MAX_LINKS) { /* (4 N entries: only when N > NETWORK_MAX_N, refused before) */
            model_error(m, "link_%d_i: more than %d links", k + 1, NETWORK_MAX_LINKS);
            return -1;
        }
        lk.i = (i < j ? i : j) - 1;
        lk.j = (i < j ? j : i) - 1;
        lk.w = v->link_w[k];
        lk.t_on = v->link_t_on[k];
        lk.t_off = v->link_t_off[k];
        for (q = c->n_links; q > 0; q--) {
            const Link *p = &c->links[q - 1];
            if (p->i < lk.i || (p->i == lk.i && (p->j < lk.j || (p->j == lk.j && !(lk.t_on < p->t_on))))) {
                break;
            }
            c->links[q] = *p;
        }
        c->links[q] = lk;
        c->n_links++;
    }
    return 0;
}

/* _config: the network's configuration from the parameters */
static int config_of(ModelInstance *m, NetworkConfig *c) {
    const ModelVariables *v = &m->v;
    int i, all_negative = 1;
    memset(c, 0, sizeof *c);
    if (links_of(m, c)) {
        return -1;
    }
    for (i = 0; i < N; i++) {
        all_negative &= v->phase[i] < 0.0;
    }
    if (choice(m, "mac", v->mac, MAC_COUNT, MAC_CHOICES, &c->mac)) {
        return -1;
    }
    c->period = v->period;
    c->has_phases = !all_negative;
    for (i = 0; i < N; i++) {
        c->phases[i] = v->phase[i];
    }
    c->slot = v->slot;
    c->guard = v->guard;
    c->payload_bytes = v->payload_bytes;
    c->bit_rate = v->bit_rate;
    c->bits = v->bits;
    c->xi_range = v->xi_range;
    c->xi_dot_range = v->xi_dot_range;
    c->sound_speed = v->sound_speed;
    c->extra_delay = v->extra_delay;
    if (choice(m, "loss_model", v->loss_model, LOSS_COUNT, LOSS_CHOICES, &c->loss.model)) {
        return -1;
    }
    c->loss.p = v->loss_p;
    c->loss.p_gb = v->loss_p_gb;
    c->loss.p_bg = v->loss_p_bg;
    c->loss.loss_good = v->loss_good;
    c->loss.loss_bad = v->loss_bad;
    c->loss.range_max = v->loss_range_max;
    c->loss.p_at_range_max = v->loss_p_at_range_max;
    c->seed = v->seed;
    if (choice(m, "estimator", v->estimator, ESTIMATOR_COUNT, ESTIMATOR_CHOICES, &c->estimator)) {
        return -1;
    }
    c->has_trigger = v->trigger != 0;
    c->c0 = v->trigger_c0;
    c->c1 = v->trigger_c1;
    c->alpha = v->trigger_alpha;
    c->topology_period = v->topology_period;
    return 0;
}

/* _configure: bands, normalisation lengths and the network from the parameters (what evolved kept when the
 * parameters are set again mid-run) */
static ModelStatus configure(ModelInstance *m) {
    ModelState *s = &m->s;
    NetworkConfig c;
    char msg[MESSAGE], r[PY_REPR_SIZE];
    int i, rc;
    m->stale = 0;
    if (MODEL_N_VEHICLES > NETWORK_MAX_N) {
        return model_error(m, "the C sync FMU serves fleets of up to %d vehicles (NETWORK_MAX_N), this one is built for %d",
                           NETWORK_MAX_N, MODEL_N_VEHICLES);
    }
    for (i = 0; i < N; i++) {
        s->bands[i].u_min = m->v.u_min[i];
        s->bands[i].u_max = m->v.u_max[i];
    }
    if (check_bands(s->bands, N, 1e-9, msg, sizeof msg)) {
        return model_error(m, "%s", msg);
    }
    for (i = 0; i < N; i++) {
        s->rho[i] = m->v.rho[i];
        if (!(s->rho[i] > 0.0)) {
            py_repr(s->rho[i], r, sizeof r);
            return model_error(m, "rho_%d = %s: normalisation lengths must be > 0", i + 1, r);
        }
    }
    if (config_of(m, &c)) {
        return MODEL_ERROR;
    }
    if (s->has_network && s->has_delivered) { /* parameters reset mid-run (state restore): keep what evolved */
        rc = network_reconfigure(&s->network, &c, N, s->rho, s->t0, msg, sizeof msg);
    } else {
        rc = network_init(&s->network, &c, N, s->rho, s->t0, msg, sizeof msg);
    }
    if (rc) {
        s->has_network = 0;
        return model_error(m, "%s", msg);
    }
    s->has_network = 1;
    return MODEL_OK;
}

ModelStatus model_instantiate(ModelInstance *m) {
    memset(&m->s, 0, sizeof m->s);
    m->dirty = 1;
    m->stale = 1;
    return MODEL_OK;
}

ModelStatus model_setup_experiment(ModelInstance *m, double start_time) {
    m->s.t0 = m->s.t = start_time;
    return MODEL_OK;
}

ModelStatus model_enter_initialization(ModelInstance *m) {
    ModelStatus status = configure(m);
    m->dirty = 1;
    return status;
}

ModelStatus model_exit_initialization(ModelInstance *m) {
    ModelStatus status;
    m->s.has_network = 0;
    status = configure(m);
    if (status != MODEL_OK) {
        return status;
    }
    if (m->v.event_log[0]) {
        FILE *f = fopen(m->v.event_log, "w");
        if (!f) {
            return model_error(m, "event_log: cannot open '%s' for writing", m->v.event_log);
        }
        fputs(EVENT_LOG_HEADER, f);
        fclose(f);
    }
    m->dirty = 1;
    return MODEL_OK;
}

/* a list of floats as Python prints it: "[1.0, 2.5]" */
static void list_text(const double *values, int n, char *out, size_t size) {
    size_t pos = 0;
    int i;
    char r[PY_REPR_SIZE];
    pos += (size_t)snprintf(out, size, "[");
    for (i = 0; i < n && pos < size; i++) {
        py_repr(values[i], r, sizeof r);
        pos += (size_t)snprintf(out + pos, size - pos, "%s%s", i ? ", " : "", r);
    }
    if (pos < size) {
        snprintf(out + pos, size - pos, "]");
    }
}

/* _explain: the speed command failed; every input of every vehicle */
static ModelStatus command_failed(ModelInstance *m, const char *what) {
    static const char *const kinds[8] = {"xi", "xi_dot", "ratio", "ratio_dot", "offset", "offset_dot", "x", "y"};
    const ModelVariables *v = &m->v;
    const double *columns[8];
    char names_text[8 * N][24];
    const char *names[8 * N];
    double values[8 * N];
    char msg[4 * MESSAGE];
    int k, i;
    columns[0] = v->xi, columns[1] = v->xi_dot, columns[2] = v->ratio, columns[3] = v->ratio_dot;
    columns[4] = v->offset, columns[5] = v->offset_dot, columns[6] = v->x, columns[7] = v->y;
    for (k = 0; k < 8; k++) {
        for (i = 0; i < N; i++) {
            snprintf(names_text[k * N + i], sizeof names_text[0], "%s_%d", kinds[k], i + 1);
            names[k * N + i] = names_text[k * N + i];
            values[k * N + i] = columns[k][i];
        }
    }
    explain(m->instance_name, what, m->s.t, names, values, 8 * N, NULL, msg, sizeof msg);
    return model_error(m, "%s", msg);
}

ModelStatus model_refresh(ModelInstance *m) {
    ModelState *s = &m->s;
    ModelVariables *v = &m->v;
    Network *net = &s->network;
    double Le[N], Le_dot[N], u_d[N], u_d_dot[N], total_u = 0.0, total_rate = 0.0;
    char msg[MESSAGE];
    double t = s->t;
    int i;
    if (m->stale && s->has_network) { /* parameters set during initialisation mode */
        ModelStatus status = configure(m);
        if (status != MODEL_OK) {
            return status;
        }
    }
    if (!s->has_network) { /* not initialised yet */
        return MODEL_OK;
    }
    if (!s->has_delivered || s->delivered_at != t) {
        if (network_deliver(net, t, msg, sizeof msg)) {
            return model_error(m, "%s", msg);
        }
        s->delivered_at = t;
        s->has_delivered = 1;
    }
    network_coupling(net, t, v->xi, v->xi_dot, v->offset, v->offset_dot, Le, Le_dot);
    speed_from_coupling(N, Le, Le_dot, v->ratio, v->ratio_dot, s->rho, s->bands, u_d, u_d_dot);
    for (i = 0; i < N; i++) {
        total_u += u_d[i];
    }
    for (i = 0; i < N; i++) {
        total_rate += u_d_dot[i];
    }
    if (!isfinite(total_u + total_rate)) {
        char a[MESSAGE / 2 - 16], b[MESSAGE / 2 - 16], what[MESSAGE + 128];
        list_text(u_d, N, a, sizeof a);
        list_text(u_d_dot, N, b, sizeof b);
        snprintf(what, sizeof what, "the consensus speed command (non-finite result: u_d = %s, u_d_dot = %s)", a, b);
        return command_failed(m, what);
    }
    for (i = 0; i < N; i++) {
        v->u_d[i] = u_d[i];
        v->u_d_dot[i] = u_d_dot[i];
        v->s_hat[i] = v->xi[i] / s->rho[i];
    }
    if (!net->ideal) { /* (on an ideal network they keep their start values: no packet, age 0) */
        for (i = 0; i < N; i++) {
            v->tx[i] = net->tx[i];
            v->rx[i] = net->rx[i];
            v->lost[i] = net->lost[i];
        }
        network_age(net, t, v->age);
    }
    m->dirty = 0;
    return MODEL_OK;
}

/* _write_events: the events since the last write, appended to the event log */
static ModelStatus write_events(ModelInstance *m) {
    Network *net = &m->s.network;
    int k;
    if (net->n_events && m->v.event_log[0]) {
        FILE *f = fopen(m->v.event_log, "a");
        if (!f) {
            net->n_events = 0;
            return model_error(m, "event_log: cannot open '%s' for appending", m->v.event_log);
        }
        for (k = 0; k < net->n_events; k++) {
            char line[EVENT_LOG_LINE_SIZE];
            event_log_line(&net->events[k], line);
            fputs(line, f);
        }
        fclose(f);
    }
    net->n_events = 0;
    return MODEL_OK;
}

ModelStatus model_do_step(ModelInstance *m, double t, double h) {
    ModelState *s = &m->s;
    ModelVariables *v = &m->v;
    char msg[MESSAGE];
    s->t = t;
    if (!s->has_network) {
        return model_error(m, "%s: doStep before initialisation", m->instance_name);
    }
    /* delivered at this point already (the master's times and ours may differ in the last bit: the network's
     * event times carry a tolerance EPS far above that), and no input set since: no refresh */
    if (m->dirty || !s->has_delivered || fabs(s->delivered_at - s->t) > 0.01 * NETWORK_EPS) {
        ModelStatus status = model_refresh(m);
        if (status != MODEL_OK) {
            return status;
        }
    }
    if (!s->network.ideal) { /* (an ideal network sends nothing and logs no event) */
        if (network_transmit(&s->network, s->t, v->xi, v->xi_dot, v->x, v->y, msg, sizeof msg)) {
            return model_error(m, "%s", msg);
        }
        if (write_events(m) != MODEL_OK) {
            return MODEL_ERROR;
        }
    }
    s->t = t + h;
    m->dirty = 1;
    return MODEL_OK;
}

void model_terminate(ModelInstance *m) {
    if (m->s.has_network) {
        write_events(m);
    }
}
