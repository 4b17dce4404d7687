/* The vehicle model's coefficients as FMU parameters: the C twin of src/auvsync_fmu_support/coefficients.py's
 * parameters_of, for every C model that declares them (COEFFICIENTS: one member of the generated
 * ModelVariables per field of VehicleParameters, under the field's name). */
#ifndef AUVSYNC_COEFFICIENTS_H
#define AUVSYNC_COEFFICIENTS_H

#include "vehicle_model.h"

/* VehicleParameters p from the variables *v (a ModelVariables) of a model; check it with vehicle_parameters_check */
#define PARAMETERS_OF(v, p)                                                                                    \
    do {                                                                                                       \
        (p).m = (v)->m;                                                                                        \
        (p).I_z = (v)->I_z;                                                                                    \
        (p).X_udot = (v)->X_udot;                                                                              \
        (p).Y_vdot = (v)->Y_vdot;                                                                              \
        (p).N_rdot = (v)->N_rdot;                                                                              \
        (p).X_uabsu = (v)->X_uabsu;                                                                            \
        (p).X_vv = (v)->X_vv;                                                                                  \
        (p).Y_uv = (v)->Y_uv;                                                                                  \
        (p).Y_vabsv = (v)->Y_vabsv;                                                                            \
        (p).Y_ur = (v)->Y_ur;                                                                                  \
        (p).N_uv = (v)->N_uv;                                                                                  \
        (p).N_vabsv = (v)->N_vabsv;                                                                            \
        (p).N_ur = (v)->N_ur;                                                                                  \
        (p).N_rabsr = (v)->N_rabsr;                                                                            \
        (p).length = (v)->length;                                                                              \
    } while (0)

#endif
