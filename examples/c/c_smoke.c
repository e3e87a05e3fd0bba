/* The mptrack C API from C99: the header compiles as C, and a controller with the default
 * settings tracks a straight line for 2 s. Exits non-zero on failure. */
#include <math.h>
#include <stdio.h>

#include <mptrack.h>

int main(void) {
    enum { ROWS = 101 };
    MptrackReferenceRow rows[ROWS];
    for (int k = 0; k < ROWS; ++k) {
        /* 10 s straight along s at 10 m/s. */
        MptrackReferenceRow r = {0};
        r.t = 0.1 * k;
        r.s = 1.0 * k;
        r.v = 10.0;
        rows[k] = r;
    }
    MptrackController *ctl = NULL;
    MptrackError err;
    /* No TOML: the paper's defaults. */
    MptrackStatus code = mptrack_controller_new(NULL, 0, rows, ROWS, NULL, 0, &ctl, &err);
    if (code != MPTRACK_OK) {
        fprintf(stderr, "mptrack_controller_new: %s: %s\n", mptrack_status_name(code), err.message);
        return 1;
    }
    int failed = 0;
    for (int k = 0; k < 100; ++k) {
        double t = 0.02 * k;
        double x[MPTRACK_NX] = {10.0 * t, 0.0, 0.0, 0.0, 10.0, 0.0};
        MptrackStepOutput out;
        code = mptrack_controller_step(ctl, t, x, &out, &err);
        if (code != MPTRACK_OK || !isfinite(out.u_cmd[0]) ||
            (out.status != MPTRACK_STEP_SOLVED && out.status != MPTRACK_STEP_TRACKING)) {
            fprintf(stderr, "step %d: %s, %s\n", k, mptrack_status_name(code),
                    mptrack_step_status_name(out.status));
            failed = 1;
            break;
        }
        /* On the reference with zero error: no steering. */
        if (fabs(out.u_cmd[0]) > 1e-6) {
            fprintf(stderr, "step %d: delta_in = %g rad on a straight line\n", k, out.u_cmd[0]);
            failed = 1;
            break;
        }
    }
    mptrack_controller_free(ctl);
    printf("C smoke test: %s\n", failed ? "FAILED" : "ok");
    return failed;
}
