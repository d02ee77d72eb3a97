/* PPRPlant equations: the open-loop manipulator under the input forces.
 * Only the robot (ppr.h) and the integrator (integrate.h): no controller. */
#include <stdio.h>
#include <string.h>

#include "integrate.h"
#include "model_hooks.h"
#include "ppr.h"
#include "ppr_checks.h"

int model_validate(const ModelData *d, char *msg, size_t msg_len) {
    return ppr_check_params(&d->robot, msg, msg_len);
}

int model_check_state(const ModelData *d, char *msg, size_t msg_len) {
    (void)d; (void)msg; (void)msg_len;   /* every field is a variable, checked by the layer */
    return 0;
}

void model_initialize(ModelData *d) { memcpy(d->z, d->z0, sizeof d->z); }

void model_update_outputs(ModelData *d) { (void)d; /* outputs are the state */ }

static void plant_derivative(void *ctx, const double z[PPR_NZ], double dz[PPR_NZ]) {
    const ModelData *d = (const ModelData *)ctx;
    ppr_plant_derivative(&d->robot, d->F, z, dz);
}

int model_do_step(ModelData *d, double t_end, char *msg, size_t msg_len) {
    return rk4_integrate(plant_derivative, d, d->z, &d->time, t_end, d->step_size,
                         NULL, NULL, msg, msg_len);
}
