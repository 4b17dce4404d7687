/* The sync FMU's private state (flat: the FMU state is a byte copy of it) and its handles.
 *
 * ModelState mirrors the Python slave's attributes (src/sync_fmu/slave.py): the network with everything
 * that evolves (packets in flight, what each vehicle knows, the links' generators, the counters), the
 * checked speed bands and normalisation lengths, the time and start time, and when the packets were last
 * delivered.  The network's capacities follow from NETWORK_MAX_N, which the generated network_size.h sets to
 * this FMU's N (src/auvsync_c/core/network.h), so every fleet size is served; a capacity exceeded during a
 * run is an Error naming it.  The event log is opened and closed at every write, as the Python does, so
 * there is no handle to keep. */
#ifndef AUVSYNC_SYNC_MODEL_STATE_H
#define AUVSYNC_SYNC_MODEL_STATE_H

#include "consensus.h"
#include "network.h"

/* the fleet this FMU is generated for */
#define SYNC_N MODEL_N_VEHICLES
#if NETWORK_MAX_N < MODEL_N_VEHICLES
#error "network_size.h: NETWORK_MAX_N is smaller than the fleet of the generated variables.h"
#endif

typedef struct {
    int has_network;        /* Python: _network is not None */
    int has_delivered;      /* Python: _delivered_at is not None */
    double delivered_at;
    double t, t0;
    SpeedBand bands[SYNC_N];
    double rho[SYNC_N];
    Network network;
} ModelState;

typedef struct {
    int unused;             /* (no handle: C99 has no empty struct) */
} ModelHandles;

#endif
