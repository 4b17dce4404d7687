/* controller_sanitize.c - the C controller FMU's sources linked into one program, for a build with
 * -fsanitize=address,undefined: every path type built from its parameters (the spline and the
 * waypoints from the path_points text), stepped, its FMU state saved, serialised, restored, reset
 * and re-initialised with another path, a refused text, and every instance freed.  The sanitizers
 * report any invalid access, leak or undefined operation and make the program fail.
 *
 * usage: controller_sanitize (compiled with -I<the FMU's sources/> and all of its .c files)
 * Output: one line per run, "<path_type> <lambda> <F> <Gamma>" at its end (%.17g).
 * Exit codes: 0 ok, 3 an FMI call failed where it should not, 4 a refusal that was not refused. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h" /* (the generated variables.h: value references, the token) */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%d %s] %s: %s\n", (int)status, category, name, message);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

#define CHECK(call) do { if ((call) > fmi2Warning) { fprintf(stderr, "failed: %s\n", #call); return 3; } } while (0)

static int set_real(fmi2Component c, fmi2ValueReference vr, double value) {
    return fmi2SetReal(c, &vr, 1, &value);
}

static int set_integer(fmi2Component c, fmi2ValueReference vr, int value) {
    return fmi2SetInteger(c, &vr, 1, &value);
}

/* steps of a vehicle near the target (it follows lambda's point loosely); returns the last F and Gamma */
static int run(fmi2Component c, int steps, double t0, double out[3]) {
    const fmi2ValueReference inputs[12] = {VR_x, VR_y, VR_psi, VR_u, VR_v, VR_r, VR_u_d, VR_u_d_dot,
                                           VR_current_x, VR_current_y, VR_u_r, VR_v_r};
    const fmi2ValueReference outputs[3] = {VR_lam, VR_F, VR_Gamma};
    double values[12], t = t0;
    int k;
    for (k = 0; k < steps; k++) {
        values[0] = 0.3 * k;
        values[1] = 0.5 + 0.1 * (k % 7);
        values[2] = 0.05 * (k % 5);
        values[3] = 1.0;
        values[4] = 0.02;
        values[5] = 0.01;
        values[6] = 1.0;
        values[7] = 0.0;
        values[8] = 0.1;
        values[9] = -0.05;
        values[10] = 0.9;
        values[11] = 0.0;
        CHECK(fmi2SetReal(c, inputs, 12, values));
        CHECK(fmi2GetReal(c, outputs, 3, out));
        CHECK(fmi2DoStep(c, t, k % 3 ? 0.05 : 0.1, fmi2True));
        t += k % 3 ? 0.05 : 0.1;
    }
    return 0;
}

static int configure(fmi2Component c, int path_type, const char *points, double offset, int compensation) {
    fmi2ValueReference vr = VR_path_points;
    CHECK(set_integer(c, VR_path_type, path_type));
    CHECK(set_real(c, VR_path_offset, offset));
    CHECK(set_integer(c, VR_current_compensation, compensation));
    CHECK(set_real(c, VR_path_turn_radius, 2.0));
    CHECK(set_real(c, VR_poly_a2, 1.0));
    CHECK(set_real(c, VR_poly_b3, 0.01));
    CHECK(fmi2SetString(c, &vr, 1, &points));
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    return 0;
}

int main(void) {
    const char *spline = "0 0; 6 2; 12 -2; 18 4; 24 0; 30 3; 36 0";
    const char *waypoints = "0 0; 12 0; 12 9; 25 9; 25 20";
    double out[3], again[3];
    fmi2Component c, d;
    fmi2FMUstate state = NULL, copy = NULL;
    fmi2Byte *bytes;
    size_t size;
    int type;
    for (type = 0; type <= 5; type++) {
        c = fmi2Instantiate("c", fmi2CoSimulation, MODEL_TOKEN, "", &CALLBACKS, fmi2False, fmi2False);
        if (c == NULL) return 3;
        if (configure(c, type, type == 4 ? spline : waypoints, type == 2 ? 0.0 : 0.5, type % 3)) return 3;
        if (run(c, 40, 0.0, out)) return 3;
        CHECK(fmi2GetFMUstate(c, &state));
        if (run(c, 30, 3.0, out)) return 3;
        CHECK(fmi2SetFMUstate(c, state));
        if (run(c, 30, 3.0, again)) return 3;
        if (memcmp(out, again, sizeof out) != 0) return 3;
        CHECK(fmi2SerializedFMUstateSize(c, state, &size));
        bytes = malloc(size);
        CHECK(fmi2SerializeFMUstate(c, state, bytes, size));
        /* a second instance of other parameters takes the state: its path is rebuilt from the restored ones */
        d = fmi2Instantiate("d", fmi2CoSimulation, MODEL_TOKEN, "", &CALLBACKS, fmi2False, fmi2False);
        if (d == NULL || configure(d, (type + 1) % 6, type == 3 ? spline : waypoints, 0.0, 0)) return 3;
        CHECK(fmi2DeSerializeFMUstate(d, bytes, size, &copy));
        CHECK(fmi2SetFMUstate(d, copy));
        if (run(d, 30, 3.0, again)) return 3;
        if (memcmp(out, again, sizeof out) != 0) return 3;
        free(bytes);
        CHECK(fmi2FreeFMUstate(c, &state));
        CHECK(fmi2FreeFMUstate(d, &copy));
        /* reset, then another path on the same instance */
        CHECK(fmi2Reset(c));
        if (configure(c, 4, spline, -0.5, 2) || run(c, 20, 0.0, again)) return 3;
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
        fmi2FreeInstance(d); /* not terminated: the layer terminates it */
        printf("%d %.17g %.17g %.17g\n", type, out[0], out[1], out[2]);
    }
    /* a refused text: an error, and nothing leaks */
    c = fmi2Instantiate("c", fmi2CoSimulation, MODEL_TOKEN, "", &CALLBACKS, fmi2False, fmi2False);
    if (c == NULL) return 3;
    if (configure(c, 3, "0 0; 1 x; 2 2", 0.0, 0) != 3) return 4;
    fmi2FreeInstance(c);
    return 0;
}
