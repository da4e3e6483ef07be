/*
 * krigopt evaluator plugin ABI, version 1.1 (see docs/plugin-abi.md).
 *
 * This header is the single source of truth of the ABI. A plugin is a shared library that
 * exports exactly one symbol, krigopt_plugin_entry_v1; everything else is reached through the
 * function table it returns. The Rust mirror in plugins/sdk is checked against this file (sizes
 * and field offsets) by a test, so change both together.
 *
 * Memory: the host owns x, y, status, err, buf and every trace buffer, valid only during the
 * call. The plugin owns its instances (freed only by destroy) and its static strings. Nothing is
 * freed across the boundary. Error text is truncated to fit and always NUL-terminated when the
 * capacity is > 0.
 *
 * Threads: with no flags the host calls one instance from one thread at a time. With
 * KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL the host may give each worker
 * thread its own instance.
 *
 * Versions: minor versions only append fields to krigopt_plugin_v1. The host reads an appended
 * field only when the negotiated minor (the smaller of the host's and the table's abi_minor) is
 * at least the field's minor AND the table's struct_size covers the field; an appended function
 * pointer may be NULL, which means "not offered". So a 1.0 plugin runs unchanged in a 1.1 host,
 * and a 1.1 plugin runs in a 1.0 host. A 1.0 source compiled against this header still works (the
 * appended entries are zero, i.e. not offered), but -Wextra warns about the missing initializers:
 * add NULL, NULL.
 *
 * A plugin that offers 1.1 entries answers a 1.0 host (host->abi_minor == 0) with a table whose
 * abi_minor is 0 and whose describe writes no "traces" key: a 1.0 host rejects unknown keys in the
 * description. examples/c_plugin/cquad.c shows the two tables.
 *
 * Compiles cleanly as C99 and as C++ with -Wall -Wextra -Werror.
 */
#ifndef KRIGOPT_PLUGIN_H
#define KRIGOPT_PLUGIN_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define KRIGOPT_ABI_MAJOR 1
#define KRIGOPT_ABI_MINOR 1

/* status codes returned by plugin functions */
#define KRIGOPT_OK               0
#define KRIGOPT_EVAL_FAILED      1  /* the model has no value at this x (divergence, ...) */
#define KRIGOPT_BAD_ARGUMENT     2  /* wrong sizes, bad config text, NULL pointer */
#define KRIGOPT_FATAL            3  /* instance unusable (a caught panic or exception): host recreates it */
#define KRIGOPT_INCOMPATIBLE     4  /* no common ABI version */

/* flags: what the host may do */
#define KRIGOPT_FLAG_INSTANCE_SEND       1u  /* an instance may be moved to another thread */
#define KRIGOPT_FLAG_INSTANCES_PARALLEL  2u  /* distinct instances may evaluate concurrently */
#define KRIGOPT_FLAG_STOCHASTIC          4u  /* outputs depend on the seed */

typedef struct krigopt_host {
    uint32_t struct_size;      /* sizeof(krigopt_host) as the host knows it */
    uint32_t abi_major;        /* 1 */
    uint32_t abi_minor;        /* the highest minor the host understands */
} krigopt_host;

typedef struct krigopt_instance krigopt_instance;   /* opaque, owned by the plugin */

/* ABI 1.1. Receives one sample of a trace: `row` holds n_traces values, one per trace of the
   description, in its order. `row` belongs to the plugin and is valid only during the call (the
   host copies it). Returns KRIGOPT_OK to go on; any other value asks the plugin to stop at once
   and return that value from `trace` (the host's buffers are full, say). Called only from inside
   `trace`, on the thread that called it. */
typedef int32_t (*krigopt_trace_sink)(void *sink_ctx, const double *row, int32_t n_traces);

typedef struct krigopt_plugin_v1 {
    uint32_t struct_size;      /* sizeof(krigopt_plugin_v1) as the plugin knows it */
    uint32_t abi_major;        /* 1 */
    uint32_t abi_minor;        /* <= host->abi_minor */
    uint32_t flags;
    const char *name;          /* static UTF-8, e.g. "microgrid" */
    const char *version;       /* static UTF-8, e.g. "0.1.0" */
    const char *description;   /* static UTF-8, one line */

    /* Writes the problem description (JSON, see docs/plugin-abi.md) for `config` into buf,
       NUL-terminated, if cap is large enough; always returns the number of bytes needed
       including the NUL, or a negative value if config is invalid (the message is then written
       to buf if it fits). An input may carry optional typing beside its bounds, read by hosts
       that know it and ignored by older ones: "type" ("continuous", "integer", "ordinal"),
       "levels" (ordinal), "scale" ("linear", "log"), "fixed", e.g.
       {"name":"order","lower":1,"upper":8,"type":"integer"}. */
    int64_t (*describe)(const char *config, char *buf, int64_t cap);

    /* Creates an instance from `config` (JSON object text; "" or "{}" means defaults). */
    int32_t (*create)(const char *config, uint64_t seed, krigopt_instance **out,
                      char *err, int64_t err_cap);

    void (*destroy)(krigopt_instance *instance);

    /* Evaluates one point. y[0] is the objective (minimised); y[1..n_out) are observations.
       The host pre-fills y with NaN. On KRIGOPT_EVAL_FAILED the message goes to err. */
    int32_t (*evaluate)(krigopt_instance *instance, const double *x, int32_t n_in,
                        uint64_t seed, double *y, int32_t n_out, char *err, int64_t err_cap);

    /* ---- ABI 1.1 (appended; each may be NULL: not offered) ---------------------------------- */

    /* Evaluates n_jobs (x, seed) jobs in one call, e.g. a trial's replicates, so the plugin may
       simulate them together. Job j reads x[j*n_in .. (j+1)*n_in) and seeds[j], writes
       y[j*n_out .. (j+1)*n_out) (pre-filled with NaN), status[j] (pre-filled with -1) and, on a
       failure, its message at err + j*err_cap (err_cap bytes per job). Each job's result must
       equal evaluate(x_j, seeds[j]) bit for bit.
       Returns KRIGOPT_OK when it has set every status[j] (each KRIGOPT_OK, _EVAL_FAILED,
       _BAD_ARGUMENT or _FATAL); KRIGOPT_BAD_ARGUMENT (NULL pointer, wrong sizes, n_jobs < 0,
       message in job 0's slot) when no job ran; KRIGOPT_FATAL when the instance is unusable and
       no status can be trusted (message in job 0's slot). A job with status KRIGOPT_FATAL made
       the instance unusable: the host destroys it after the call, keeps that job's error, and
       evaluates every later job whose status is KRIGOPT_FATAL again, one by one, on a fresh
       instance (so a plugin that cannot go on after a fatal job reports the rest FATAL too). */
    int32_t (*evaluate_batch)(krigopt_instance *instance, int64_t n_jobs, const double *x,
                              int32_t n_in, const uint64_t *seeds, double *y, int32_t n_out,
                              int32_t *status, char *err, int64_t err_cap);

    /* Evaluates one (x, seed) as evaluate does (same y), and passes the time series declared in
       the description's "traces" to sink(sink_ctx, row, n_traces), one call per recorded sample,
       in time order, during this one simulation. `every` >= 1 keeps every every-th sample of the
       plugin's own sampling (the plugin documents its rate; the first sample is always kept).
       n_traces must equal the number of declared traces. Returns KRIGOPT_OK, _EVAL_FAILED (the
       rows delivered are then discarded), _BAD_ARGUMENT, _FATAL, or the first non-OK value the
       sink returned. */
    int32_t (*trace)(krigopt_instance *instance, const double *x, int32_t n_in, uint64_t seed,
                     int64_t every, krigopt_trace_sink sink, void *sink_ctx, int32_t n_traces,
                     double *y, int32_t n_out, char *err, int64_t err_cap);
} krigopt_plugin_v1;

/* The only exported symbol. Returns KRIGOPT_OK and sets *out to a static table whose abi_minor
   is at most host->abi_minor, or KRIGOPT_INCOMPATIBLE when host->abi_major is not 1. Reads
   host->abi_minor only when host->struct_size covers it. */
int32_t krigopt_plugin_entry_v1(const krigopt_host *host, const krigopt_plugin_v1 **out);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* KRIGOPT_PLUGIN_H */
