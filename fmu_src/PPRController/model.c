/* PPRController equations: the active partly stable law's forces at the
 * measured state (sctm.h, the same code as PPRSCTM's right-hand side).  No
 * state: a step only advances the time. */
#include "model_hooks.h"
#include "sctm.h"

int model_validate(const ModelData *d, char *msg, size_t msg_len) {
    return sctm_check_laws(&d->set, msg, msg_len);
}

int model_check_state(const ModelData *d, char *msg, size_t msg_len) {
    (void)d; (void)msg; (void)msg_len;   /* every field is a variable, checked by the layer */
    return 0;
}

void model_update_outputs(ModelData *d) {
    SCTMContext ctx = {&d->set, d->controller, NULL, {0.0, 0, 0}, 0, 0, 0.0};   /* no cost sums */
    sctm_forces(&ctx, d->z, d->F);
    d->det = ctx.info.det;
}

void model_initialize(ModelData *d) { model_update_outputs(d); }

int model_do_step(ModelData *d, double t_end, char *msg, size_t msg_len) {
    (void)msg; (void)msg_len;   /* nothing to integrate: the outputs follow the inputs */
    d->time = t_end;
    return 0;
}
