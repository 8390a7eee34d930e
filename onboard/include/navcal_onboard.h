/*
 * navcal_onboard.h: the C interface of navcal-onboard, the allocation-free stepwise
 * calibration core for flight software (docs/onboard.md).
 *
 * Hand-written, kept in step with onboard/src/{engine,ffi,status}.rs by a test
 * (cli's onboard tests compare every function name, status value, struct size and field
 * offset with the Rust side). C99; no allocation; every function returns a status.
 *
 * Use: a state buffer of navcal_onboard_state_size(degree, harmonics) bytes (or the
 * NAVCAL_ONBOARD_STATE_BYTES_* constant of the configuration), 8-byte aligned;
 * navcal_onboard_init once; then per pass navcal_onboard_begin_pass, navcal_onboard_add_star
 * for every stored star (stars of one image consecutive), navcal_onboard_end_pass, until
 * end_pass returns NAVCAL_ONBOARD_DONE (or a negative status); then navcal_onboard_result
 * and navcal_onboard_health.
 */
#ifndef NAVCAL_ONBOARD_H
#define NAVCAL_ONBOARD_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Statuses (navcal_onboard::Status). */
#define NAVCAL_ONBOARD_OK 0
#define NAVCAL_ONBOARD_CONTINUE 1
#define NAVCAL_ONBOARD_DONE 2
#define NAVCAL_ONBOARD_NULL_POINTER (-1)
#define NAVCAL_ONBOARD_BAD_ALIGNMENT (-2)
#define NAVCAL_ONBOARD_BUFFER_TOO_SMALL (-3)
#define NAVCAL_ONBOARD_BAD_CONFIG (-4)
#define NAVCAL_ONBOARD_BAD_STATE (-5)
#define NAVCAL_ONBOARD_BAD_STAR (-6)
#define NAVCAL_ONBOARD_BEHIND_CAMERA (-7)
#define NAVCAL_ONBOARD_TOO_FEW_STARS (-8)
#define NAVCAL_ONBOARD_SINGULAR (-9)
#define NAVCAL_ONBOARD_NOT_FINITE (-10)
#define NAVCAL_ONBOARD_REJECTED (-11)

/* Which steps run (navcal_onboard_config.stages). */
#define NAVCAL_ONBOARD_STAGES_EXTERNAL 1u
#define NAVCAL_ONBOARD_STAGES_INTERNAL 2u
#define NAVCAL_ONBOARD_STAGES_STEPWISE 3u

/* How a stage ended (navcal_onboard_health.state). */
#define NAVCAL_ONBOARD_STAGE_NOT_RUN 0u
#define NAVCAL_ONBOARD_STAGE_RUNNING 1u
#define NAVCAL_ONBOARD_STAGE_CONVERGED_STEP 2u
#define NAVCAL_ONBOARD_STAGE_CONVERGED_STALL 3u
#define NAVCAL_ONBOARD_STAGE_ITERATION_CAP 4u
#define NAVCAL_ONBOARD_STAGE_FAILED 5u

#define NAVCAL_ONBOARD_MAX_ITERATIONS 50
#define NAVCAL_ONBOARD_MAX_TERMS 21
#define NAVCAL_ONBOARD_MAX_ORBIT 12

/* State sizes in bytes per configuration (degree, orbit harmonics). */
#define NAVCAL_ONBOARD_STATE_BYTES_D1 3864u
#define NAVCAL_ONBOARD_STATE_BYTES_D2 5280u
#define NAVCAL_ONBOARD_STATE_BYTES_D3 8288u
#define NAVCAL_ONBOARD_STATE_BYTES_D4 13848u
#define NAVCAL_ONBOARD_STATE_BYTES_D5 23160u

typedef struct navcal_onboard_config {
    uint32_t width;           /* detector size, px */
    uint32_t height;
    uint32_t stages;          /* NAVCAL_ONBOARD_STAGES_* */
    uint32_t max_iterations;  /* 1..NAVCAL_ONBOARD_MAX_ITERATIONS (host default 50) */
    double sigma_t;           /* tangent sigma the residuals are divided by, rad; 1 = unit weights */
    double attitude_sigma_rad;/* per-image attitude prior sigma per axis, rad; 0 = no attitude term */
    double step_tolerance;    /* on the scaled step (host default 1e-9) */
    double cost_tolerance;    /* relative cost change (host default 1e-12) */
    double gate_k;            /* sigma gate after the first pass; 0 = off */
    double orbit_period_s;    /* orbit harmonics of the mounting: period and phase 0, s */
    double orbit_t0_s;
} navcal_onboard_config;

typedef struct navcal_onboard_start {
    uint32_t degree;          /* polynomial degree 1..5 */
    uint32_t harmonics;       /* orbit harmonics of the mounting 0..2 */
    double mounting_rad[3];   /* start pitch, roll, yaw */
    double orbit_rad[NAVCAL_ONBOARD_MAX_ORBIT]; /* first 6*harmonics read (0 to start) */
    double ax[NAVCAL_ONBOARD_MAX_TERMS];        /* first (degree+1)(degree+2)/2 read */
    double ay[NAVCAL_ONBOARD_MAX_TERMS];
} navcal_onboard_start;

typedef struct navcal_onboard_star {
    uint64_t image;           /* stars of one image are consecutive and share q and t */
    double q[4];              /* reported attitude, scalar first, inertial -> ADCS */
    double v[3];              /* catalogue direction, inertial unit vector (aberration applied) */
    double s;                 /* centroid sample, px */
    double l;                 /* centroid line, px */
    double t;                 /* image time, s (orbit harmonics only) */
} navcal_onboard_star;

typedef struct navcal_onboard_health {
    uint32_t state;           /* NAVCAL_ONBOARD_STAGE_* */
    int32_t failure;          /* status of a failed stage, else 0 */
    uint32_t iterations;
    uint32_t passes;
    uint32_t rank;            /* numerical rank of the last solve's matrix */
    uint32_t free;            /* free parameters of the stage */
    uint64_t stars_used;      /* in the last pass */
    uint64_t stars_rejected;  /* by the sigma gate, last pass */
    uint64_t stars_skipped;   /* invalid or behind the camera, last pass */
    uint64_t rows;            /* residual rows of the last normals */
    double initial_cost;      /* whitened sum of squared residuals */
    double final_cost;
    double rms;
    double pivot_ratio;       /* spread of the scaled Cholesky pivots (condition) */
    double history_cost[NAVCAL_ONBOARD_MAX_ITERATIONS];
    double history_step[NAVCAL_ONBOARD_MAX_ITERATIONS];
} navcal_onboard_health;

typedef struct navcal_onboard_result {
    uint32_t degree;
    uint32_t harmonics;
    uint32_t terms;           /* meaningful entries of ax, ay */
    uint32_t running;         /* 1 until the calibration has finished */
    double mounting_rad[3];   /* pitch, roll, yaw */
    double orbit_rad[NAVCAL_ONBOARD_MAX_ORBIT]; /* pitch.cos1, pitch.sin1, ..., roll..., yaw... */
    double ax[NAVCAL_ONBOARD_MAX_TERMS];        /* on scaled coordinates, rad */
    double ay[NAVCAL_ONBOARD_MAX_TERMS];
} navcal_onboard_result;

size_t navcal_onboard_state_size(uint32_t degree, uint32_t harmonics);

int32_t navcal_onboard_init(void *state, size_t size, const navcal_onboard_config *cfg,
                            const navcal_onboard_start *start);

int32_t navcal_onboard_begin_pass(void *state);

int32_t navcal_onboard_add_star(void *state, const navcal_onboard_star *star);

int32_t navcal_onboard_end_pass(void *state);

int32_t navcal_onboard_get_result(void *state, navcal_onboard_result *out);

int32_t navcal_onboard_get_health(void *state, uint32_t stage, navcal_onboard_health *out);

#ifdef __cplusplus
}
#endif

#endif /* NAVCAL_ONBOARD_H */
