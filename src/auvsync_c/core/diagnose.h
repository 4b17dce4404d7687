/* Messages that name the quantity a failed computation of an FMU was about: the C twin of
 * src/auvsync_fmu_support/diagnose.py's explain (the same text for the same values). */
#ifndef AUVSYNC_DIAGNOSE_H
#define AUVSYNC_DIAGNOSE_H

#include <stddef.h>

/* "<instance>: <what> at t = <time> s failed; non-finite: ...; largest: ...[ (cause)][; diverged hint]" into out.
 * names/values: the n quantities that went into or came out of the computation; cause may be NULL. */
void explain(const char *instance, const char *what, double time, const char *const *names, const double *values, int n,
             const char *cause, char *out, size_t size);

#endif
