/* Decentralised speed adaptation, eqs. (19)-(21) of Xiang, Liu, Lapierre, Jouvencel (2012): the C twin of
 * src/auvsync_core/consensus.py (the Python module states the law, the frames and the normalisation).
 * Pure functions on plain arrays indexed by vehicle (0-based); no FMI, no allocation. */
#ifndef AUVSYNC_CONSENSUS_H
#define AUVSYNC_CONSENSUS_H

#include <stddef.h>

/* One weighted undirected edge i < j (0-based) with a_ij > 0: an entry of Graph.weights. */
typedef struct {
    int i, j;
    double w;
} Edge;

/* Normalised speed band of one vehicle [1/s] (m/s when rho = 1 m). */
typedef struct {
    double u_min, u_max;
} SpeedBand;

/* 0.5 (u_min + u_max), SpeedBand.mid. */
double band_mid(SpeedBand b);

/* Graph.components: the connected components of n vertices joined by edges, by union-find in the Python's
 * order.  Writes root[v] = the smallest vertex of v's component (0-based) for every v (scratch: n ints in
 * parent) and returns the number of components. */
int components(int n, const Edge *edges, size_t n_edges, int *parent, int *root);

/* Graph.components written as the Python prints the list of lists of 1-based vertices: "[[1, 2], [3]]". */
int components_text(int n, const int *root, char *out, size_t size);

/* laplacian_apply for one vertex: sum_j a_ij (x_i - x_j) over its (neighbour, weight) pairs, left to right. */
double laplacian_row(int i, const int *nbr, const double *w, size_t count, const double *values);

/* check_bands: 0 when every band is usable and the midpoints are common (eq. (20)); otherwise -1 and
 * the Python's ValueError message in msg. */
int check_bands(const SpeedBand *bands, int n, double rel_tol, char *msg, size_t size);

/* speed_from_coupling: eq. (21) given each vehicle's coupling (L e)_i and its rate; writes u_d, u_d_dot. */
void speed_from_coupling(int n, const double *Le, const double *Le_dot, const double *ratio, const double *ratio_dot,
                         const double *rho, const SpeedBand *bands, double *u_d, double *u_d_dot);

/* speed_command on a fixed graph given as per-vertex neighbour lists (nbr_start[i] .. nbr_start[i + 1] in
 * nbr, w): writes u_d, u_d_dot, s_hat; scratch: 4 n doubles. */
void speed_command(int n, const double *xi, const double *xi_dot, const double *ratio, const double *ratio_dot,
                   const double *offsets, const double *offsets_dot, const double *rho, const SpeedBand *bands,
                   const int *nbr_start, const int *nbr, const double *w, double *scratch,
                   double *u_d, double *u_d_dot, double *s_hat);

/* linear_gain: max_i (u_max_i - u_min_i) / (2 pi). */
double linear_gain(const SpeedBand *bands, int n);

/* lyapunov_VS: 0.5 sum over edges of a_ij (e_i - e_j)^2, eq. (19). */
double lyapunov_VS(const double *e, const Edge *edges, size_t n_edges);

#endif
