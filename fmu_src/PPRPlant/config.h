/* PPRPlant: the PPR planar manipulator alone, driven by the two carriage
 * forces.  Start values are the paper's Table 1. */
#ifndef CONFIG_H
#define CONFIG_H

#include "integrate.h"   /* PPR_TIME_EPS, the FMI layer's tolerance on the communication point */
#include "model_api.h"
#include "ppr.h"
#include "ppr_variables.h"

#define MODEL_IDENTIFIER PPRPlant
#define MODEL_NAME "PPRPlant"
#define MODEL_GUID "{5b1d3a2e-8c44-4f0e-9a51-2f6c1d7e0a01}"
#define MODEL_DESCRIPTION \
    "PPR planar manipulator (X carriage, Y carriage, passive arm) of Udawatta et al. 2002, eq. (1), (9), (10)"
#define MODEL_STOP_TIME 10.0
#define MODEL_STEP_SIZE 0.01

typedef struct {
    double time;
    PPRParams robot;
    double z0[PPR_NZ];
    double step_size;
    double F[PPR_M_U];   /* inputs */
    double z[PPR_NZ];    /* state = outputs */
} ModelData;

#define MODEL_VARIABLES(X) \
    PPR_ROBOT_VARIABLES(X, robot) \
    X(fx, "fx", VT_REAL, CA_INPUT, VA_CONTINUOUS, IN_NONE, 0.0, NONE, NONE, "N", F[0], "Force on the X carriage") \
    X(fy, "fy", VT_REAL, CA_INPUT, VA_CONTINUOUS, IN_NONE, 0.0, NONE, NONE, "N", F[1], "Force on the Y carriage") \
    PPR_STATE_OUTPUTS(X)

/* <ModelStructure>: the (output, input) pairs in which setting the input changes the output at
 * once, without a step.  The plant's outputs are its state: none. */
#define MODEL_DIRECT_DEPENDENCIES(D)

#endif
