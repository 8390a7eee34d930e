/*
 * replay.c: how flight software drives navcal-onboard (docs/onboard.md), as a program that
 * replays stored stars from a feed file. It keeps the stars of the calibration window in
 * its own buffer (on board: the star tracker's store), owns the core's state as a static
 * array, runs passes until the core says done, and prints the result, each stage's health,
 * the C struct sizes (a test compares them with the Rust side) and the stack each call used
 * (measured by painting the stack).
 *
 * Feed (text): "navcal-onboard-feed 1", then degree harmonics, width height stages
 * max_iterations, sigma_t attitude_sigma_rad step_tolerance cost_tolerance gate_k
 * orbit_period_s orbit_t0_s, the start mounting (3), ax and ay (terms each), the orbit
 * coefficients (6 harmonics), "stars N" and N lines "image q0 q1 q2 q3 v0 v1 v2 s l t".
 *
 * Build: cc -std=c99 -Wall -Wextra -Werror replay.c -I../include ../../target/onboard/libnavcal_onboard.a -lm
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "navcal_onboard.h"

#define MAX_STARS 400000u
#define PAINT_BYTES (96u * 1024u)
#define PAINT 0xA5

static navcal_onboard_star stars[MAX_STARS];
/* The largest configuration (degree 5, two harmonics) fits; 8-byte aligned. */
static uint64_t state[32768 / 8];

/* Stack painting: paint and probe have the same frame, so their arrays cover the same
 * addresses, which the call made between them used from the top down. */
static __attribute__((noinline)) unsigned paint(void) {
    volatile unsigned char buf[PAINT_BYTES];
    for (size_t i = 0; i < PAINT_BYTES; i++) {
        buf[i] = PAINT;
    }
    return buf[0];
}

/* probe reads what the call left in memory it never wrote itself: that is the measurement. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
static __attribute__((noinline)) size_t probe(void) {
    volatile unsigned char buf[PAINT_BYTES];
    size_t i = 0;
    while (i < PAINT_BYTES && buf[i] == PAINT) {
        i++;
    }
    return PAINT_BYTES - i;
}
#pragma GCC diagnostic pop

enum { CALL_INIT, CALL_BEGIN, CALL_ADD, CALL_END, CALL_RESULT, CALL_HEALTH, CALLS };
static const char *const call_names[CALLS] = {"init", "begin_pass", "add_star", "end_pass",
                                              "result", "health"};
static size_t stack_used[CALLS];

static void note(int call, size_t used) {
    if (used > stack_used[call]) {
        stack_used[call] = used;
    }
}

static int read_doubles(FILE *f, double *out, size_t n) {
    for (size_t i = 0; i < n; i++) {
        if (fscanf(f, "%lf", &out[i]) != 1) {
            return 0;
        }
    }
    return 1;
}

static int read_feed(const char *path, navcal_onboard_config *cfg, navcal_onboard_start *start,
                     size_t *n_stars) {
    uint32_t *degree = &start->degree, *harmonics = &start->harmonics;
    FILE *f = fopen(path, "r");
    char magic[32];
    unsigned version = 0, n = 0;
    double c[7];
    if (f == NULL) {
        fprintf(stderr, "replay: cannot open %s\n", path);
        return 0;
    }
    if (fscanf(f, "%31s %u", magic, &version) != 2 || strcmp(magic, "navcal-onboard-feed") != 0 ||
        version != 1 ||
        fscanf(f, "%" SCNu32 " %" SCNu32 " %" SCNu32 " %" SCNu32 " %" SCNu32 " %" SCNu32, degree,
               harmonics, &cfg->width, &cfg->height, &cfg->stages, &cfg->max_iterations) != 6 ||
        !read_doubles(f, c, 7)) {
        fprintf(stderr, "replay: %s: not a feed file\n", path);
        fclose(f);
        return 0;
    }
    cfg->sigma_t = c[0];
    cfg->attitude_sigma_rad = c[1];
    cfg->step_tolerance = c[2];
    cfg->cost_tolerance = c[3];
    cfg->gate_k = c[4];
    cfg->orbit_period_s = c[5];
    cfg->orbit_t0_s = c[6];
    n = (*degree + 1u) * (*degree + 2u) / 2u;
    if (n > NAVCAL_ONBOARD_MAX_TERMS || 6u * *harmonics > NAVCAL_ONBOARD_MAX_ORBIT ||
        !read_doubles(f, start->mounting_rad, 3) || !read_doubles(f, start->ax, n) ||
        !read_doubles(f, start->ay, n) || !read_doubles(f, start->orbit_rad, 6u * *harmonics) ||
        fscanf(f, "%31s %u", magic, &n) != 2 ||
        strcmp(magic, "stars") != 0 || n > MAX_STARS) {
        fprintf(stderr, "replay: %s: bad start or star count\n", path);
        fclose(f);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        navcal_onboard_star *s = &stars[i];
        double rest[10];
        if (fscanf(f, "%" SCNu64, &s->image) != 1 || !read_doubles(f, rest, 10)) {
            fprintf(stderr, "replay: %s: star %zu is not 11 numbers\n", path, i + 1);
            fclose(f);
            return 0;
        }
        memcpy(s->q, rest, sizeof s->q);
        memcpy(s->v, rest + 4, sizeof s->v);
        s->s = rest[7];
        s->l = rest[8];
        s->t = rest[9];
    }
    fclose(f);
    *n_stars = n;
    return 1;
}

static void print_doubles(const char *name, const double *v, size_t n) {
    printf("%s", name);
    for (size_t i = 0; i < n; i++) {
        printf(" %.17g", v[i]);
    }
    printf("\n");
}

/* One calibration: passes over the stored stars until the core is done. */
static int32_t calibrate(size_t n_stars, uint32_t *passes) {
    int32_t st = NAVCAL_ONBOARD_CONTINUE;
    *passes = 0;
    while (st == NAVCAL_ONBOARD_CONTINUE) {
        (void)paint();
        st = navcal_onboard_begin_pass(state);
        note(CALL_BEGIN, probe());
        if (st != NAVCAL_ONBOARD_OK) {
            return st;
        }
        for (size_t i = 0; i < n_stars; i++) {
            if (i == 0 || i + 1 == n_stars) {
                (void)paint();
                (void)navcal_onboard_add_star(state, &stars[i]);
                note(CALL_ADD, probe());
            } else {
                /* A skipped star (bad, behind the camera, gated) is counted in the health;
                 * the pass goes on. */
                (void)navcal_onboard_add_star(state, &stars[i]);
            }
        }
        (void)paint();
        st = navcal_onboard_end_pass(state);
        note(CALL_END, probe());
        (*passes)++;
    }
    return st;
}

int main(int argc, char **argv) {
    navcal_onboard_config cfg;
    navcal_onboard_result result;
    navcal_onboard_health health;
    navcal_onboard_start start;
    uint32_t passes = 0;
    size_t n_stars = 0, need;
    int32_t st;
    if (argc != 2) {
        fprintf(stderr, "usage: replay FEED\n");
        return 2;
    }
    printf("sizes config %zu star %zu health %zu result %zu start %zu\n",
           sizeof(navcal_onboard_config), sizeof(navcal_onboard_star),
           sizeof(navcal_onboard_health), sizeof(navcal_onboard_result),
           sizeof(navcal_onboard_start));
    memset(&start, 0, sizeof start);
    if (!read_feed(argv[1], &cfg, &start, &n_stars)) {
        return 2;
    }
    need = navcal_onboard_state_size(start.degree, start.harmonics);
    printf("state %zu\n", need);
    if (need == 0 || need > sizeof state) {
        fprintf(stderr, "replay: degree %" PRIu32 " with %" PRIu32 " harmonics: no state\n",
                start.degree, start.harmonics);
        return 2;
    }
    (void)paint();
    st = navcal_onboard_init(state, sizeof state, &cfg, &start);
    note(CALL_INIT, probe());
    if (st != NAVCAL_ONBOARD_OK) {
        fprintf(stderr, "replay: init: status %" PRId32 "\n", st);
        return 1;
    }
    st = calibrate(n_stars, &passes);
    printf("status %" PRId32 " passes %" PRIu32 "\n", st, passes);
    (void)paint();
    if (navcal_onboard_get_result(state, &result) != NAVCAL_ONBOARD_OK) {
        return 1;
    }
    note(CALL_RESULT, probe());
    print_doubles("mounting", result.mounting_rad, 3);
    print_doubles("ax", result.ax, result.terms);
    print_doubles("ay", result.ay, result.terms);
    print_doubles("orbit", result.orbit_rad, 6u * result.harmonics);
    for (uint32_t k = 0; k < 2; k++) {
        (void)paint();
        if (navcal_onboard_get_health(state, k, &health) != NAVCAL_ONBOARD_OK) {
            return 1;
        }
        note(CALL_HEALTH, probe());
        printf("stage %" PRIu32 " state %" PRIu32 " iterations %" PRIu32 " passes %" PRIu32
               " used %" PRIu64 " rejected %" PRIu64 " skipped %" PRIu64 " rank %" PRIu32
               " rms %.6e pivot_ratio %.3e\n",
               k, health.state, health.iterations, health.passes, health.stars_used,
               health.stars_rejected, health.stars_skipped, health.rank, health.rms,
               health.pivot_ratio);
    }
    printf("stack");
    for (int c = 0; c < CALLS; c++) {
        printf(" %s=%zu", call_names[c], stack_used[c]);
    }
    printf("\n");
    return st == NAVCAL_ONBOARD_DONE ? 0 : 1;
}
