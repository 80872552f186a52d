/* fmu_model.h: what a flexlink FMU model provides to the FMI 2.0 co-simulation wrapper
 * (fmu_wrapper.c). The model's memory is one flat struct (no pointers): the wrapper
 * allocates it, copies it for fmi2GetFMUstate and serialises it byte for byte.
 *
 * Status codes of the hooks: 0 ok, -1 unknown value reference, -2 the value is refused
 * (*msg says why), -3 not settable in this phase.
 */
#ifndef FLEXLINK_FMU_MODEL_H
#define FLEXLINK_FMU_MODEL_H

#include <stddef.h>

#define FMU_OK 0
#define FMU_UNKNOWN (-1)
#define FMU_REFUSED (-2)
#define FMU_NOT_NOW (-3)

/* phases in which a value is set */
#define FMU_PHASE_INSTANTIATED 0
#define FMU_PHASE_INITIALIZATION 1
#define FMU_PHASE_STEP 2

size_t fmu_model_size(void);
void fmu_model_reset(void *m);                  /* start values */
int fmu_model_initialize(void *m, double t0_s, const char **msg); /* leaving initialization mode */
int fmu_model_set_real(void *m, unsigned vr, double v, int phase, const char **msg);
int fmu_model_set_integer(void *m, unsigned vr, int v, int phase, const char **msg);
int fmu_model_set_boolean(void *m, unsigned vr, int v, int phase, const char **msg);
int fmu_model_get_real(void *m, unsigned vr, double *v);
int fmu_model_get_integer(void *m, unsigned vr, int *v);
int fmu_model_get_boolean(void *m, unsigned vr, int *v);
/* advance from t_s to t_s + h_s with the inputs held */
int fmu_model_do_step(void *m, double t_s, double h_s, const char **msg);

#endif /* FLEXLINK_FMU_MODEL_H */
