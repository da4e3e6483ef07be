/*
 * cquad: a noisy quadratic as a krigopt plugin written in plain C (C99), ABI 1.1.
 *
 *   f(x) = sum_i (x_i - 1)^2 + noise * N(0, 1)     on [-5, 5]^dim
 *
 * Outputs: "f" (the objective, with noise) and "f_exact" (without noise, as an observation).
 * Config (JSON object; "" or "{}" means defaults): {"dim": 3, "noise": 0.0}.
 * The normal draw comes only from the evaluate seed, so the same (x, seed) gives the same y.
 * A point with a non-finite coordinate has no value (KRIGOPT_EVAL_FAILED, naming the coordinate).
 *
 * ABI 1.1 entries: evaluate_batch (a loop over the jobs with a status and a message per job) and
 * trace, whose two series are the running sum over the coordinates: "i" (1..dim) and "partial"
 * (sum_{k<=i} (x_k - 1)^2; the last sample is f_exact). One sample per coordinate; `every` keeps
 * every every-th one, starting with the first. A 1.0 host gets a 1.0 table, whose describe writes
 * no "traces" key (a 1.0 host rejects keys it does not know).
 *
 * Build (from the repository root):
 *   gcc -shared -fPIC -O2 -Wall -Wextra -Werror -I plugins/include \
 *       -o libkrigopt_cquad.so examples/c_plugin/cquad.c -lm
 *
 * It shows every rule of docs/plugin-abi.md a C plugin must follow: one exported symbol, a static
 * table, the describe size protocol, NUL-terminated truncated error text, no global mutable
 * state (so the flags allow parallel instances), and randomness drawn from the seed argument.
 */
#include "krigopt_plugin.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CQUAD_MAX_DIM 64

struct krigopt_instance {
    int dim;
    double noise;
};

/* Copies msg into err (capacity cap), truncated, always NUL-terminated when cap > 0. Returns the
   bytes needed for the whole message including the NUL. Truncation may split a multi-byte
   character, but every message here is ASCII. */
static int64_t put_text(char *err, int64_t cap, const char *msg) {
    int64_t len = (int64_t)strlen(msg);
    if (err != NULL && cap > 0) {
        int64_t n = len < cap - 1 ? len : cap - 1;
        memcpy(err, msg, (size_t)n);
        err[n] = '\0';
    }
    return len + 1;
}

static const char *skip_ws(const char *p) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    return p;
}

/* Parses the flat config object {"dim": <int>, "noise": <number>}. Writes a message to msg
   (size msg_cap) and returns 0 on error. Only what this plugin needs: no nesting, no escapes. */
static int parse_config(const char *text, int *dim, double *noise, char *msg, size_t msg_cap) {
    *dim = 3;
    *noise = 0.0;
    const char *p = skip_ws(text);
    if (*p == '\0') return 1;                  /* "" means defaults */
    if (*p != '{') {
        snprintf(msg, msg_cap, "config must be a JSON object");
        return 0;
    }
    p = skip_ws(p + 1);
    if (*p == '}') return 1;
    for (;;) {
        char key[32];
        size_t k = 0;
        if (*p != '"') {
            snprintf(msg, msg_cap, "config: expected a quoted key");
            return 0;
        }
        p++;
        while (*p != '"' && *p != '\0') {
            if (k + 1 < sizeof key) key[k++] = *p;
            p++;
        }
        key[k] = '\0';
        if (*p != '"') {
            snprintf(msg, msg_cap, "config: unterminated key");
            return 0;
        }
        p = skip_ws(p + 1);
        if (*p != ':') {
            snprintf(msg, msg_cap, "config: expected ':' after \"%s\"", key);
            return 0;
        }
        p = skip_ws(p + 1);
        char *end = NULL;
        double v = strtod(p, &end);
        if (end == p) {
            snprintf(msg, msg_cap, "config key `%s` must be a number", key);
            return 0;
        }
        p = skip_ws(end);
        if (strcmp(key, "dim") == 0) {
            if (v != floor(v) || v < 1 || v > CQUAD_MAX_DIM) {
                snprintf(msg, msg_cap, "config key `dim` must be an integer in 1..%d", CQUAD_MAX_DIM);
                return 0;
            }
            *dim = (int)v;
        } else if (strcmp(key, "noise") == 0) {
            if (!(v >= 0.0) || isinf(v)) {
                snprintf(msg, msg_cap, "config key `noise` must be a finite number >= 0");
                return 0;
            }
            *noise = v;
        } else {
            snprintf(msg, msg_cap, "unknown config key `%s`; known keys: dim, noise", key);
            return 0;
        }
        if (*p == ',') {
            p = skip_ws(p + 1);
            continue;
        }
        if (*p == '}' && *skip_ws(p + 1) == '\0') return 1;
        snprintf(msg, msg_cap, "config: expected ',' or a final '}'");
        return 0;
    }
}

/* The description JSON; `traces` only for a 1.1 host. */
static int64_t describe_json(const char *config, char *buf, int64_t cap, int traces) {
    char msg[256];
    int dim;
    double noise;
    if (config == NULL) return -put_text(buf, cap, "config is NULL");
    if (!parse_config(config, &dim, &noise, msg, sizeof msg)) return -put_text(buf, cap, msg);

    /* Build the JSON in a local buffer first; 64 inputs need well under 4 KiB. Every input here
       is continuous; an input may also declare "type":"integer" (whole bounds), "type":"ordinal"
       with "levels":[...], "scale":"log" (bounds > 0) or "fixed":v, e.g.
       {"name":"order","lower":1,"upper":8,"type":"integer"} (docs/plugin-abi.md). */
    char json[4096];
    size_t n = 0;
    n += (size_t)snprintf(json + n, sizeof json - n, "{\"inputs\":[");
    for (int i = 0; i < dim; i++)
        n += (size_t)snprintf(json + n, sizeof json - n, "%s{\"name\":\"x%d\",\"lower\":-5,\"upper\":5}",
                              i ? "," : "", i + 1);
    n += (size_t)snprintf(json + n, sizeof json - n,
                          "],\"outputs\":[{\"name\":\"f\"},{\"name\":\"f_exact\"}],"
                          "\"stochastic\":%s,\"config\":{\"dim\":%d,\"noise\":%.17g}%s}",
                          noise > 0 ? "true" : "false", dim, noise,
                          traces ? ",\"traces\":[{\"name\":\"i\"},{\"name\":\"partial\"}]" : "");
    int64_t needed = (int64_t)n + 1;
    /* The size protocol: write only if it fits whole; always return the bytes needed. */
    if (buf != NULL && cap >= needed) memcpy(buf, json, (size_t)needed);
    return needed;
}

static int64_t cquad_describe(const char *config, char *buf, int64_t cap) {
    return describe_json(config, buf, cap, 1);
}

static int64_t cquad_describe_1_0(const char *config, char *buf, int64_t cap) {
    return describe_json(config, buf, cap, 0);
}

static int32_t cquad_create(const char *config, uint64_t seed, krigopt_instance **out, char *err,
                            int64_t err_cap) {
    char msg[256];
    int dim;
    double noise;
    (void)seed; /* nothing random at creation */
    if (out == NULL || config == NULL) {
        put_text(err, err_cap, "create: NULL argument");
        return KRIGOPT_BAD_ARGUMENT;
    }
    *out = NULL;
    if (!parse_config(config, &dim, &noise, msg, sizeof msg)) {
        put_text(err, err_cap, msg);
        return KRIGOPT_BAD_ARGUMENT;
    }
    krigopt_instance *inst = (krigopt_instance *)malloc(sizeof *inst);
    if (inst == NULL) {
        put_text(err, err_cap, "out of memory");
        return KRIGOPT_FATAL;
    }
    inst->dim = dim;
    inst->noise = noise;
    *out = inst;
    return KRIGOPT_OK;
}

static void cquad_destroy(krigopt_instance *instance) { free(instance); }

/* splitmix64: a tiny, good-enough generator seeded from the evaluate seed. */
static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform01(uint64_t *state) { /* in (0, 1] */
    return ((double)(splitmix64(state) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

/* One evaluation, shared by evaluate, evaluate_batch and trace (so all three agree bit for
   bit). Sizes are the caller's to check. */
static int32_t eval_one(const krigopt_instance *instance, const double *x, uint64_t seed,
                        double *y, char *err, int64_t err_cap) {
    double f = 0.0;
    for (int i = 0; i < instance->dim; i++) {
        if (!isfinite(x[i])) {
            char msg[64];
            snprintf(msg, sizeof msg, "x[%d] is not finite", i);
            put_text(err, err_cap, msg);
            return KRIGOPT_EVAL_FAILED;
        }
        f += (x[i] - 1.0) * (x[i] - 1.0);
    }
    double z = 0.0;
    if (instance->noise > 0.0) { /* Box-Muller from the seed only */
        uint64_t state = seed;
        double u1 = uniform01(&state), u2 = uniform01(&state);
        z = sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
    }
    y[0] = f + instance->noise * z;
    y[1] = f;
    return KRIGOPT_OK;
}

static int32_t check_sizes(const krigopt_instance *instance, int32_t n_in, int32_t n_out,
                           char *err, int64_t err_cap) {
    if (n_in != instance->dim || n_out != 2) {
        char msg[128];
        snprintf(msg, sizeof msg, "expected n_in = %d and n_out = 2, got n_in = %d and n_out = %d",
                 instance->dim, (int)n_in, (int)n_out);
        put_text(err, err_cap, msg);
        return KRIGOPT_BAD_ARGUMENT;
    }
    return KRIGOPT_OK;
}

static int32_t cquad_evaluate(krigopt_instance *instance, const double *x, int32_t n_in,
                              uint64_t seed, double *y, int32_t n_out, char *err,
                              int64_t err_cap) {
    if (instance == NULL || x == NULL || y == NULL) {
        put_text(err, err_cap, "evaluate: NULL argument");
        return KRIGOPT_BAD_ARGUMENT;
    }
    int32_t rc = check_sizes(instance, n_in, n_out, err, err_cap);
    if (rc != KRIGOPT_OK) return rc;
    return eval_one(instance, x, seed, y, err, err_cap);
}

/* ABI 1.1: the jobs one after the other, each with its own status and error slot. A plugin whose
   model can share work between jobs (a trial's replicates) would do so here. */
static int32_t cquad_evaluate_batch(krigopt_instance *instance, int64_t n_jobs, const double *x,
                                    int32_t n_in, const uint64_t *seeds, double *y,
                                    int32_t n_out, int32_t *status, char *err,
                                    int64_t err_cap) {
    if (n_jobs < 0) {
        put_text(err, err_cap, "evaluate_batch: n_jobs < 0");
        return KRIGOPT_BAD_ARGUMENT;
    }
    if (n_jobs == 0) return KRIGOPT_OK;
    if (instance == NULL || x == NULL || seeds == NULL || y == NULL || status == NULL) {
        put_text(err, err_cap, "evaluate_batch: NULL argument");
        return KRIGOPT_BAD_ARGUMENT;
    }
    int32_t rc = check_sizes(instance, n_in, n_out, err, err_cap);
    if (rc != KRIGOPT_OK) return rc;
    for (int64_t j = 0; j < n_jobs; j++) {
        char *slot = (err != NULL && err_cap > 0) ? err + j * err_cap : NULL;
        status[j] = eval_one(instance, x + j * n_in, seeds[j], y + j * n_out, slot, err_cap);
    }
    return KRIGOPT_OK;
}

/* ABI 1.1: the running sum over the coordinates, one sink call per kept sample, during this one
   evaluation; nothing is kept after the call. */
static int32_t cquad_trace(krigopt_instance *instance, const double *x, int32_t n_in,
                           uint64_t seed, int64_t every, krigopt_trace_sink sink, void *sink_ctx,
                           int32_t n_traces, double *y, int32_t n_out, char *err,
                           int64_t err_cap) {
    if (instance == NULL || x == NULL || y == NULL || sink == NULL) {
        put_text(err, err_cap, "trace: NULL argument");
        return KRIGOPT_BAD_ARGUMENT;
    }
    int32_t rc = check_sizes(instance, n_in, n_out, err, err_cap);
    if (rc != KRIGOPT_OK) return rc;
    if (n_traces != 2 || every < 1) {
        put_text(err, err_cap, "trace: expected n_traces = 2 and every >= 1");
        return KRIGOPT_BAD_ARGUMENT;
    }
    rc = eval_one(instance, x, seed, y, err, err_cap);
    if (rc != KRIGOPT_OK) return rc;
    double partial = 0.0;
    for (int i = 0; i < instance->dim; i++) {
        partial += (x[i] - 1.0) * (x[i] - 1.0);
        if (i % every != 0) continue;
        double row[2];
        row[0] = (double)(i + 1);
        row[1] = partial;
        rc = sink(sink_ctx, row, 2);
        if (rc != KRIGOPT_OK) { /* the host asked to stop */
            put_text(err, err_cap, "trace stopped by the host");
            return rc;
        }
    }
    return KRIGOPT_OK;
}

/* No global mutable state: instances may move between threads and run in parallel. */
#define CQUAD_FLAGS \
    (KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL | KRIGOPT_FLAG_STOCHASTIC)

/* The table for a 1.1 host. */
static const krigopt_plugin_v1 CQUAD_TABLE = {
    sizeof(krigopt_plugin_v1),
    KRIGOPT_ABI_MAJOR,
    1,
    CQUAD_FLAGS,
    "cquad",
    "0.2.0",
    "noisy quadratic sum (x_i - 1)^2, a C example plugin",
    cquad_describe,
    cquad_create,
    cquad_destroy,
    cquad_evaluate,
    cquad_evaluate_batch,
    cquad_trace,
};

/* The table for a 1.0 host: minor 0, no traces in the description, no 1.1 entries. */
static const krigopt_plugin_v1 CQUAD_TABLE_1_0 = {
    sizeof(krigopt_plugin_v1),
    KRIGOPT_ABI_MAJOR,
    0,
    CQUAD_FLAGS,
    "cquad",
    "0.2.0",
    "noisy quadratic sum (x_i - 1)^2, a C example plugin",
    cquad_describe_1_0,
    cquad_create,
    cquad_destroy,
    cquad_evaluate,
    NULL,
    NULL,
};

int32_t krigopt_plugin_entry_v1(const krigopt_host *host, const krigopt_plugin_v1 **out) {
    if (host == NULL || out == NULL) return KRIGOPT_BAD_ARGUMENT;
    if (host->abi_major != KRIGOPT_ABI_MAJOR) return KRIGOPT_INCOMPATIBLE;
    /* abi_minor is the third field: a host struct shorter than that is a 1.0 host. */
    int minor = host->struct_size >= 3 * sizeof(uint32_t) ? (int)host->abi_minor : 0;
    *out = minor >= 1 ? &CQUAD_TABLE : &CQUAD_TABLE_1_0;
    return KRIGOPT_OK;
}
