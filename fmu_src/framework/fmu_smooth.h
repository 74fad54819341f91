/* The hybrid-system hooks of fmu_model.h for a smooth model: no discrete modes and no
 * switching functions (n_modes = n_switches = 0), so there is nothing to locate, update or
 * check. A smooth model names these in its fmuModel instead of writing its own stubs (inline:
 * a model that needs only some of them compiles without unused-function warnings). */
#ifndef FMU_SMOOTH_H
#define FMU_SMOOTH_H

#include <stddef.h>

static inline void fmu_smooth_initial_modes(const void *work, double t, const double *y, int *modes) {
    (void)work, (void)t, (void)y, (void)modes;
}

static inline void fmu_smooth_switches(const void *work, double t, const double *y, const int *modes,
                                double *g) {
    (void)work, (void)t, (void)y, (void)modes, (void)g;
}

static inline void fmu_smooth_expected_signs(const int *modes, int *signs) { (void)modes, (void)signs; }

static inline void fmu_smooth_next_modes(const void *work, double t, const double *y, int *modes,
                                  int index, int direction) {
    (void)work, (void)t, (void)y, (void)modes, (void)index, (void)direction;
}

static inline const char *fmu_smooth_switch_name(int index) {
    (void)index;
    return "?";
}

static inline int fmu_smooth_check_modes(const void *work, double t, const double *y, const int *modes,
                                  char *msg, size_t n) {
    (void)work, (void)t, (void)y, (void)modes, (void)msg, (void)n;
    return 0;
}

/* The Model Exchange event indicators of fmu_model.h: a smooth model has none. Defined here,
 * not inline: the framework calls it by name, and this header is included once per FMU (by
 * its model.c). */
void fmu_model_event_indicators(const void *work, double t, const double *y, const int *modes,
                                double *z) {
    (void)work, (void)t, (void)y, (void)modes, (void)z;
}

#endif /* FMU_SMOOTH_H */
