/* The acoustic network of a fleet: the C twin of src/auvsync_core/network.py (the Python module describes
 * the medium access, packets, propagation, losses, estimators, the event trigger and the topology; this
 * header only the C layout).  Everything lives in one flat Network (no pointers), so that an FMU state is a
 * copy of it; its capacities follow from NETWORK_MAX_N, the largest fleet it serves.  A C FMU's generated
 * network_size.h sets it to the FMU's own N (the sync FMU's fleet; 1 in the FMUs that have no network);
 * a build without that header (the core's tests) defines it on the command line.
 *   links            4 N (the sync FMU's edge list, link_capacity of src/sync_fmu/slave.py)
 *   switch times     2 x links
 *   neighbour entries  2 x links (each usable link makes its two ends neighbours)
 *   packets in flight  NETWORK_MAX_FLIGHT = 8 x links = 32 N: a broadcast puts one packet on every usable
 *                      link of its sender, so one broadcast of every vehicle puts at most 2 x links packets
 *                      on their way; the capacity holds four broadcasts of every vehicle at once (four
 *                      periods or TDMA rounds of propagation and extra delay)
 *   events between two drains  NETWORK_MAX_EVENTS = packets in flight + N (one deliver and one transmit)
 * Everything per pair of vehicles (what a receiver knows of a sender, a link's generator) is N^2; the rest
 * is linear in N.  Exceeding a capacity is an error naming it (network_transmit, network_deliver return -1
 * with a message). */
#ifndef AUVSYNC_NETWORK_H
#define AUVSYNC_NETWORK_H

#include <stddef.h>
#include <stdint.h>

#ifndef NETWORK_MAX_N
#include "network_size.h"
#endif
#define NETWORK_MAX_LINKS (4 * NETWORK_MAX_N)
#define NETWORK_MAX_SWITCHES (2 * NETWORK_MAX_LINKS)
#define NETWORK_MAX_NEIGHBOURS (2 * NETWORK_MAX_LINKS)
#define NETWORK_MAX_FLIGHT (8 * NETWORK_MAX_LINKS)
#define NETWORK_MAX_EVENTS (NETWORK_MAX_FLIGHT + NETWORK_MAX_N)

/* a time that never comes [s]; communication points closer than NETWORK_EPS to an event count as at it */
#define NETWORK_NEVER 1e30
#define NETWORK_EPS 1e-9
/* SEED_MAX of src/auvsync_core/__init__.py: an FMI 2 Integer */
#define NETWORK_SEED_MAX 2147483647LL

enum { MAC_IDEAL, MAC_PERIODIC, MAC_TDMA, MAC_COUNT };
enum { LOSS_NONE, LOSS_BERNOULLI, LOSS_GILBERT_ELLIOTT, LOSS_RANGE, LOSS_COUNT };
enum { ESTIMATOR_HOLD, ESTIMATOR_PREDICT, ESTIMATOR_COUNT };
/* a packet's status, and the kind of a logged event */
enum { PACKET_OK, PACKET_LOST_CHANNEL, PACKET_LOST_HALF_DUPLEX, PACKET_LOST_COLLISION, EVENT_DELIVERED, EVENT_SENT };

typedef struct {
    int model;
    double p, p_gb, p_bg, loss_good, loss_bad, range_max, p_at_range_max;
} NetLoss;

/* undirected link between vehicles i and j (0-based), usable during [t_on, t_off) */
typedef struct {
    int i, j;
    double w, t_on, t_off;
} Link;

typedef struct {
    int mac;
    double period;
    int has_phases; /* 0: staggered phases (i - 1) period / N */
    double phases[NETWORK_MAX_N];
    double slot, guard;
    int64_t payload_bytes;
    double bit_rate;
    int64_t bits;
    double xi_range, xi_dot_range, sound_speed, extra_delay;
    NetLoss loss;
    int64_t seed;
    int estimator;
    int has_trigger;
    double c0, c1, alpha;
    int n_links;
    Link links[NETWORK_MAX_LINKS];
    double topology_period;
} NetworkConfig;

/* [stamp, xi, xi_dot] of a packet, when has */
typedef struct {
    int has;
    double stamp, xi, xi_dot;
} Packet;

typedef struct {
    double t_arrive, t_rx_start;
    int sender, receiver;
    double stamp, xi, xi_dot;
    int status;
} Flight;

typedef struct {
    double t;
    int kind, sender, receiver; /* receiver -1: a broadcast */
    double stamp;
} NetEvent;

typedef struct {
    NetworkConfig config;
    int n;
    double rho[NETWORK_MAX_N];
    double t0;
    int ideal;
    double T;
    int n_switches;
    double switches[NETWORK_MAX_SWITCHES];
    /* what evolves (Network.get_state) */
    int64_t next_tx[NETWORK_MAX_N];
    double busy[NETWORK_MAX_N][2];
    Packet sent[NETWORK_MAX_N];
    Packet known[NETWORK_MAX_N][NETWORK_MAX_N]; /* [receiver][sender] */
    int n_flight;
    Flight flight[NETWORK_MAX_FLIGHT];
    int64_t tx[NETWORK_MAX_N], rx[NETWORK_MAX_N], lost[NETWORK_MAX_N];
    int has_rng[NETWORK_MAX_N][NETWORK_MAX_N]; /* [sender][receiver] */
    uint64_t rng[NETWORK_MAX_N][NETWORK_MAX_N];
    int bad[NETWORK_MAX_N][NETWORK_MAX_N];
    int n_events;
    NetEvent events[NETWORK_MAX_EVENTS];
    /* scratch, not state: the neighbours at the last time asked (vehicle i's are the nbr_count[i] entries
     * from nbr_start[i] of nbr, nbr_w), and the packets due in deliver */
    int nbr_count[NETWORK_MAX_N], nbr_start[NETWORK_MAX_N];
    int nbr[NETWORK_MAX_NEIGHBOURS];
    double nbr_w[NETWORK_MAX_NEIGHBOURS];
    Flight due[NETWORK_MAX_FLIGHT];
} Network;

/* NetworkConfig.check: 0, or -1 with the Python's NetworkError message. */
int network_check(const NetworkConfig *c, int n, char *msg, size_t size);
/* check_connectivity of the links' graph (Ghabcheloo et al. 2009): 0, or -1 with the message. */
int check_connectivity(int n, const Link *links, int n_links, double topology_period, char *msg, size_t size);

/* SplitMix64 start state of the directed link sender -> receiver (_link_seed). */
uint64_t link_seed(uint64_t seed, int sender, int receiver);
double quantise(double v, double span, int64_t bits);

/* Network(config, n, rho, t0): checks the configuration (-1 with the message) and resets. */
int network_init(Network *net, const NetworkConfig *c, int n, const double *rho, double t0, char *msg, size_t size);
/* Network(config, ...) followed by set_state(old.get_state()): the new configuration, what evolved kept
 * (the pending events dropped, as set_state drops them). */
int network_reconfigure(Network *net, const NetworkConfig *c, int n, const double *rho, double t0, char *msg, size_t size);
void network_reset(Network *net);
/* The (neighbour, weight) pairs of every vehicle usable at t, into net->nbr, nbr_w, nbr_start, nbr_count. */
void network_neighbours(Network *net, double t);
double network_opportunity(const Network *net, int i, int64_t m);
double network_next_event(const Network *net, double t);
int network_deliver(Network *net, double t, char *msg, size_t size);
void network_estimate(const Network *net, const Packet *packet, double t, double *xi, double *xi_dot);
int network_transmit(Network *net, double t, const double *xi, const double *xi_dot, const double *x, const double *y,
                     char *msg, size_t size);
void network_coupling(Network *net, double t, const double *xi, const double *xi_dot, const double *offsets,
                      const double *offsets_dot, double *Le, double *Le_dot);
void network_age(Network *net, double t, double *out);

/* The header of the event log and one line of it, as event_log_lines writes it (vehicles 1-based). */
#define EVENT_LOG_HEADER "time,event,sender,receiver,stamp\n"
#define EVENT_LOG_LINE_SIZE 128
void event_log_line(const NetEvent *e, char *out);

#endif
