/*
 * delaycomp.h: C ABI of the delaycomp runtime core.
 *
 * Per-frame transport-delay compensators (NASA/CR-2007-215095) for C/C++
 * simulator hosts. A filter is built from a JSON design (the same JSON the
 * Python package and `delaycomp design ... --json` write) and runs any number
 * of independent channels.
 *
 * Conventions
 *  - Every fallible call returns a dc_status; DC_OK is 0. On error, outputs
 *    are left untouched (no partial success).
 *  - Handles are opaque; dc_filter_free(NULL) is allowed.
 *  - No call panics or aborts; an internal error returns DC_INTERNAL. A
 *    channel count whose state would exceed 2 GiB is refused
 *    (DC_INVALID_PARAMETER naming `channels`) rather than risk an abort on
 *    allocation.
 *  - Buffer lengths are checked before any buffer is read: a wrong or huge
 *    length is DC_SHAPE. A buffer of zero length may be NULL. An output
 *    buffer must not overlap an input buffer (DC_OVERLAP; no in-place use).
 *  - Non-finite input samples are replaced by the last finite value of the
 *    same input on the same channel (0 before the first), so finite input
 *    never yields a NaN output; dc_filter_nonfinite_count() counts them.
 *    Finite samples beyond the design's max_abs (default 1e9) are replaced
 *    alike and counted by dc_filter_rejected_count(). After any input, once
 *    normal input resumes, the output is finite at once and equals a fresh
 *    filter's within a bound per kind (docs/robustness.md).
 *  - double buffers must be aligned for double (DC_MISALIGNED otherwise;
 *    reading a misaligned double* would be undefined behaviour).
 *  - Every filter primes its history with its first sample.
 *  - Calls on one handle must not run concurrently; distinct handles may be
 *    used from different threads.
 *
 * Kept in the repository by hand; core/tests/header.rs fails when an export
 * of core/src/ffi.rs is missing here.
 */
#ifndef DELAYCOMP_H
#define DELAYCOMP_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Status of a call. */
typedef enum dc_status {
    DC_OK = 0,                /**< success */
    DC_NULL_POINTER = 1,      /**< a required pointer was NULL */
    DC_UTF8 = 2,              /**< the JSON text is not UTF-8 */
    DC_JSON = 3,              /**< the JSON text does not parse */
    DC_INVALID_PARAMETER = 4, /**< a design parameter, kind or version is invalid */
    DC_SHAPE = 5,             /**< a buffer length does not match the filter */
    DC_BUFFER_TOO_SMALL = 6,  /**< a caller-supplied (text or value) buffer is too small */
    DC_INTERNAL = 7,          /**< internal error; free the handle */
    DC_OVERLAP = 8,           /**< an output buffer overlaps an input buffer */
    DC_MISALIGNED = 9         /**< a double buffer is not aligned for double */
} dc_status;

/** Opaque filter handle. */
typedef struct dc_filter dc_filter;

/**
 * Build a filter from a NUL-terminated JSON design for `channels` (>= 1)
 * channels. On success *out owns a new handle (release it with
 * dc_filter_free). On failure *out is unchanged and, when err is not NULL, a
 * NUL-terminated message naming the parameter (or the JSON line and column)
 * is written to err (at most err_len bytes).
 */
dc_status dc_filter_new(const char *json, size_t channels, dc_filter **out, char *err, size_t err_len);

/** Release a handle. NULL is allowed. */
void dc_filter_free(dc_filter *f);

/**
 * Advance one frame. x holds n_x = channels * n_inputs values, channel-major
 * (x[ch * n_inputs + i] is input i of channel ch, inputs in the order of the
 * filter kind: e.g. y, dy for McFarland); out receives n_out = channels *
 * n_outputs values (out[ch * n_outputs + j]; n_outputs is 1 except for the
 * pose kinds, see dc_filter_n_outputs).
 */
dc_status dc_filter_step(dc_filter *f, const double *x, size_t n_x, double *out, size_t n_out);

/**
 * Run n_samples frames. signals[i] points at n_samples * channels values of
 * input i, sample-major (signals[i][k * channels + ch]); out receives
 * n_samples * channels * n_outputs values in the same layout
 * (out[(k * channels + ch) * n_outputs + j]). With n_samples == 0 the
 * call only checks f and n_signals, and signals and out may be NULL.
 */
dc_status dc_filter_process(dc_filter *f, const double *const *signals, size_t n_signals, size_t n_samples,
                            double *out);

/** Forget all history; the next sample primes the state again. */
dc_status dc_filter_reset(dc_filter *f);

/** Number of input signals per channel (0 for NULL). */
size_t dc_filter_n_inputs(const dc_filter *f);

/**
 * Outputs per channel and frame (0 for NULL): 1 for every scalar kind, 7 for
 * the pose kinds ("pose_*": qw, qx, qy, qz, px, py, pz, the predicted pose;
 * their inputs are the current pose in the same order, followed by the
 * measured body angular velocity wx, wy, wz for a design with
 * "rates": "gyro").
 */
size_t dc_filter_n_outputs(const dc_filter *f);

/** Number of channels (0 for NULL). */
size_t dc_filter_channels(const dc_filter *f);

/** Non-finite input samples replaced since construction or reset (0 for NULL). */
uint64_t dc_filter_nonfinite_count(const dc_filter *f);

/** Finite input samples beyond max_abs replaced since construction or reset (0 for NULL). */
uint64_t dc_filter_rejected_count(const dc_filter *f);

/**
 * Write the design as NUL-terminated JSON into buf (len bytes). *needed (when
 * not NULL) receives the size including the NUL; with a NULL or too small buf
 * the call returns DC_BUFFER_TOO_SMALL and writes nothing to buf.
 */
dc_status dc_filter_to_json(const dc_filter *f, char *buf, size_t len, size_t *needed);

/**
 * The current coefficients of channel `channel` (0-based): for kind
 * "adaptive" theta after the last frame (theta[i] multiplies v(k-i), seconds),
 * for "mcfarland"/"extrapolator" b, for "state_space_coeff" c0..c4 (for
 * "state_space_scheduled" those interpolated at the last frame); no values
 * for other kinds. *needed (when not NULL) receives the number of values; with
 * a NULL or too small out the call returns DC_BUFFER_TOO_SMALL and writes
 * nothing (with 0 values it returns DC_OK). A channel out of range gives
 * DC_INVALID_PARAMETER.
 */
dc_status dc_filter_coefficients(const dc_filter *f, size_t channel, double *out, size_t len, size_t *needed);

/**
 * The covariance P of an "adaptive" filter's channel `channel`: m*m values
 * row-major for "rls"/"rls_forgetting", 1 value (the scalar P) for
 * "sa"/"sa_forgetting", no values otherwise. Same buffer protocol as
 * dc_filter_coefficients.
 */
dc_status dc_filter_covariance(const dc_filter *f, size_t channel, double *out, size_t len, size_t *needed);

/** A static description of a status code ("unknown status code" for a value outside the enum). */
const char *dc_status_str(dc_status s);

/** The core's version, a static string. */
const char *dc_version(void);

/**
 * IEEE 1278.1 (DIS) dead reckoning of one entity state t seconds ahead, for
 * a receiver drawing a remote entity between state updates. model: "static",
 * "fpw", "rpw", "rvw", "fvw", "fpb", "rpb", "rvb" or "fvb". state: 16 values
 * px, py, pz, qw, qx, qy, qz, vx, vy, vz, ax, ay, az, wx, wy, wz (quaternion
 * body to world, scalar first; v and a in world coordinates for the *w models
 * and in body coordinates for the *b models; angular velocity in body
 * coordinates, rad/s). out: 7 values qw, qx, qy, qz, px, py, pz. A non-finite
 * value or a zero quaternion gives DC_INVALID_PARAMETER and leaves out alone.
 */
dc_status dc_dis_extrapolate(const char *model, const double *state, double t, double *out);

#ifdef __cplusplus
}
#endif

#endif /* DELAYCOMP_H */
