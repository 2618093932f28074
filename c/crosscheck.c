/*
 * C cross-check of the runtime core: runs every shared test vector of
 * testdata/vectors/ (written by tools/make_vectors.py from independent numpy
 * references; Python and Rust check the same files) through the C ABI, both
 * with dc_filter_process and frame by frame with dc_filter_step, and compares
 * with the expected output to 1e-12. Also checks the error paths.
 *
 * Usage: crosscheck VECTOR_DIR      exit 0 when every case matches.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "delaycomp.h"

#define MAX_IN 4
#define MAX_ROWS 100000

static char *slurp(const char *path) {
    FILE *fh = fopen(path, "rb");
    if (!fh) return NULL;
    fseek(fh, 0, SEEK_END);
    long n = ftell(fh);
    fseek(fh, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, fh) != (size_t)n) { free(buf); buf = NULL; }
    if (buf) buf[n] = 0;
    fclose(fh);
    return buf;
}

static int check_case(const char *dir, const char *name) {
    char path[1024];
    snprintf(path, sizeof path, "%s/%s.json", dir, name);
    char *design = slurp(path);
    if (!design) { fprintf(stderr, "%s: cannot read\n", path); return 1; }
    snprintf(path, sizeof path, "%s/%s.csv", dir, name);
    FILE *fh = fopen(path, "r");
    if (!fh) { fprintf(stderr, "%s: cannot read\n", path); free(design); return 1; }

    static double in[MAX_IN][MAX_ROWS], expected[MAX_ROWS], out[MAX_ROWS];
    char line[4096];
    size_t n_cols = 0, rows = 0;
    while (fgets(line, sizeof line, fh)) {
        if (line[0] == '#') continue;
        if (n_cols == 0) { /* header */
            n_cols = 1;
            for (char *p = line; *p; p++) if (*p == ',') n_cols++;
            continue;
        }
        char *p = line;
        for (size_t c = 0; c < n_cols; c++) {
            double v = strtod(p, &p);
            if (c + 1 < n_cols) in[c][rows] = v; else expected[rows] = v;
            if (*p == ',') p++;
        }
        rows++;
    }
    fclose(fh);
    size_t n_in = n_cols - 1;

    dc_filter *f = NULL;
    char err[512];
    dc_status s = dc_filter_new(design, 1, &f, err, sizeof err);
    free(design);
    if (s != DC_OK) { fprintf(stderr, "%s: dc_filter_new: %s: %s\n", name, dc_status_str(s), err); return 1; }
    if (dc_filter_n_inputs(f) != n_in) { fprintf(stderr, "%s: %zu inputs, file has %zu\n", name, dc_filter_n_inputs(f), n_in); dc_filter_free(f); return 1; }

    const double *sig[MAX_IN];
    for (size_t i = 0; i < n_in; i++) sig[i] = in[i];
    s = dc_filter_process(f, sig, n_in, rows, out);
    int bad = s != DC_OK;
    double worst = 0.0;
    for (size_t k = 0; k < rows && !bad; k++) {
        double e = fabs(out[k] - expected[k]) / (1.0 + fabs(expected[k]));
        if (e > worst) worst = e;
        if (!isfinite(out[k]) || e > 1e-12) { fprintf(stderr, "%s: process frame %zu: %.17g vs %.17g\n", name, k, out[k], expected[k]); bad = 1; }
    }
    dc_filter_reset(f);
    for (size_t k = 0; k < rows && !bad; k++) {
        double x[MAX_IN], y;
        for (size_t i = 0; i < n_in; i++) x[i] = in[i][k];
        if (dc_filter_step(f, x, n_in, &y, 1) != DC_OK || fabs(y - out[k]) > 1e-12) {
            fprintf(stderr, "%s: step frame %zu differs from process\n", name, k);
            bad = 1;
        }
    }
    dc_filter_free(f);
    printf("%-28s %6zu frames  max rel. error %.2e  %s\n", name, rows, worst, bad ? "FAIL" : "ok");
    return bad;
}

static int check_errors(void) {
    int bad = 0;
    dc_filter *f = NULL;
    char err[256] = "";
    if (dc_filter_new("{\"kind\":\"mcfarland\",\n \"b\": [1,}", 1, &f, err, sizeof err) != DC_JSON || f || !strstr(err, "line 2")) { fprintf(stderr, "bad JSON not reported: %s\n", err); bad = 1; }
    if (dc_filter_new("{\"kind\":\"extrapolator\",\"delay_s\":-0.1}", 1, &f, err, sizeof err) != DC_INVALID_PARAMETER || !strstr(err, "delay_s")) { fprintf(stderr, "bad delay not reported: %s\n", err); bad = 1; }
    if (dc_filter_new("{\"kind\":\"extrapolator\",\"delay_s\":0.1}", 0, &f, err, sizeof err) != DC_INVALID_PARAMETER) { fprintf(stderr, "0 channels accepted\n"); bad = 1; }
    if (dc_filter_new(NULL, 1, &f, err, sizeof err) != DC_NULL_POINTER) { fprintf(stderr, "NULL json accepted\n"); bad = 1; }
    dc_filter_free(NULL);
    if (dc_filter_new("{\"kind\":\"extrapolator\",\"delay_s\":0.1}", 2, &f, err, sizeof err) != DC_OK) { fprintf(stderr, "%s\n", err); return 1; }
    double x[4] = {1, 2, 3, 4}, y[2];
    if (dc_filter_step(f, x, 3, y, 2) != DC_SHAPE) { fprintf(stderr, "wrong step length accepted\n"); bad = 1; }
    if (dc_filter_step(f, x, 4, y, 2) != DC_OK || fabs(y[0] - 1.2) > 1e-15 || fabs(y[1] - 3.4) > 1e-15) { fprintf(stderr, "two-channel step wrong\n"); bad = 1; }
    /* In-place processing is refused; zero frames need no buffers. */
    double buf[4] = {1, 2, 3, 4};
    const double *sigs[2] = {buf, buf + 2};
    if (dc_filter_process(f, sigs, 2, 1, buf) != DC_OVERLAP) { fprintf(stderr, "in-place process accepted\n"); bad = 1; }
    if (dc_filter_process(f, NULL, 2, 0, NULL) != DC_OK) { fprintf(stderr, "zero frames refused\n"); bad = 1; }
    size_t need = 0;
    if (dc_filter_to_json(f, NULL, 0, &need) != DC_BUFFER_TOO_SMALL || need < 10) { fprintf(stderr, "to_json size query failed\n"); bad = 1; }
    char js[512];
    if (dc_filter_to_json(f, js, sizeof js, &need) != DC_OK || !strstr(js, "extrapolator")) { fprintf(stderr, "to_json failed\n"); bad = 1; }
    dc_filter_free(f);
    printf("%-28s %s\n", "error paths", bad ? "FAIL" : "ok");
    return bad;
}

int main(int argc, char **argv) {
    if (argc != 2) { fprintf(stderr, "usage: %s VECTOR_DIR\n", argv[0]); return 2; }
    char path[1024];
    snprintf(path, sizeof path, "%s/INDEX", argv[1]);
    FILE *idx = fopen(path, "r");
    if (!idx) { fprintf(stderr, "%s: cannot read\n", path); return 2; }
    printf("delaycomp core %s, C ABI cross-check\n", dc_version());
    int failed = 0, passed = 0;
    char name[256];
    while (fgets(name, sizeof name, idx)) {
        name[strcspn(name, "\r\n")] = 0;
        if (!name[0]) continue;
        if (check_case(argv[1], name)) failed++; else passed++;
    }
    fclose(idx);
    if (check_errors()) failed++; else passed++;
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
