/* A host loop at 16 ms frames (62.5 Hz) compensating 192 ms (12 frames) of visual delay
 * with McFarland's predictor, the report's coefficients (t_d = 0.192 s, T = 0.016 s, w0 = 6 pi):
 *   delaycomp design mcfarland --delay-s 0.192 --frame-s 0.016 --json
 * (tests/test_c_example.py checks them against that design).
 * Build: make c-example, or against an installed library (make install PREFIX=...):
 *   cc example.c $(pkg-config --cflags --libs delaycomp) -lm */
#include <stdio.h>
#include <math.h>
#include "delaycomp.h"

int main(void) {
    const char *design = "{\"kind\":\"mcfarland\",\"b\":[2.8613,-5.2342,2.5650]}"; /* delaycomp design mcfarland --json */
    dc_filter *f = NULL;
    char err[256];
    if (dc_filter_new(design, 1, &f, err, sizeof err) != DC_OK) { fprintf(stderr, "%s\n", err); return 1; }
    for (int k = 0; k < 6; k++) {
        double t = k * 0.016, in[2] = {sin(t), cos(t)}, y_p; /* y and its rate */
        dc_filter_step(f, in, 2, &y_p, 1);
        printf("t=%.3f y=%.4f y_p=%.4f (sin(t+0.192)=%.4f)\n", t, in[0], y_p, sin(t + 0.192));
    }
    dc_filter_free(f);
    return 0;
}
