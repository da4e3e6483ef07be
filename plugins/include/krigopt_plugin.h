/*
 * krigopt evaluator plugin ABI, version 1.0 (see docs/plugin-abi.md).
 *
 * This header is the single source of truth of the ABI. A plugin is a shared library that
 * exports exactly one symbol, krigopt_plugin_entry_v1; everything else is reached through the
 * function table it returns. The Rust mirror in plugins/sdk is checked against this file (sizes
 * and field offsets) by a test, so change both together.
 *
 * Memory: the host owns x, y, err and buf, valid only during the call. The plugin owns its
 * instances (freed only by destroy) and its static strings. Nothing is freed across the
 * boundary. Error text is truncated to fit and always NUL-terminated when the capacity is > 0.
 *
 * Threads: with no flags the host calls one instance from one thread at a time. With
 * KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL the host may give each worker
 * thread its own instance.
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
#define KRIGOPT_ABI_MINOR 0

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
       to buf if it fits). */
    int64_t (*describe)(const char *config, char *buf, int64_t cap);

    /* Creates an instance from `config` (JSON object text; "" or "{}" means defaults). */
    int32_t (*create)(const char *config, uint64_t seed, krigopt_instance **out,
                      char *err, int64_t err_cap);

    void (*destroy)(krigopt_instance *instance);

    /* Evaluates one point. y[0] is the objective (minimised); y[1..n_out) are observations.
       The host pre-fills y with NaN. On KRIGOPT_EVAL_FAILED the message goes to err. */
    int32_t (*evaluate)(krigopt_instance *instance, const double *x, int32_t n_in,
                        uint64_t seed, double *y, int32_t n_out, char *err, int64_t err_cap);
} krigopt_plugin_v1;

/* The only exported symbol. Returns KRIGOPT_OK and sets *out to a static table, or
   KRIGOPT_INCOMPATIBLE when host->abi_major is not 1. */
int32_t krigopt_plugin_entry_v1(const krigopt_host *host, const krigopt_plugin_v1 **out);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* KRIGOPT_PLUGIN_H */
