/* The equations side of a model, called by the shared FMI layer.  Each
 * model.c implements these on its own ModelData (config.h). */
#ifndef MODEL_HOOKS_H
#define MODEL_HOOKS_H

#include <stddef.h>
#include "config.h"

/* Checks the parameters before the run starts; 0 if valid, else writes
 * the reason to msg. */
int model_validate(const ModelData *d, char *msg, size_t msg_len);

/* Checks the non-variable fields of a restored (deserialised) state; 0 if
 * consistent, else writes the reason to msg. */
int model_check_state(const ModelData *d, char *msg, size_t msg_len);

/* Sets the state from the start parameters and computes the outputs
 * (entering and leaving initialisation mode). */
void model_initialize(ModelData *d);

/* Recomputes the calculated outputs from the state and the inputs.  The layer calls it
 * before a value is read after a step or after an input was set (not after each). */
void model_update_outputs(ModelData *d);

/* Advances from d->time to t_end; 0 on success, else writes why to msg and
 * leaves d at the last good state.  Need not update the calculated outputs. */
int model_do_step(ModelData *d, double t_end, char *msg, size_t msg_len);

#endif
