/* PPRController: the switched computed-torque controller alone, for a system that closes
 * PPRPlant with it.  A static map, with direct feedthrough: the measured state (inputs named as
 * PPRPlant's outputs) and the Integer input `controller` give the active partly stable law's
 * carriage forces (outputs named as PPRPlant's inputs).  No state, no integration, no cost sums. */
#ifndef CONFIG_H
#define CONFIG_H

#include "integrate.h"   /* PPR_TIME_EPS, the FMI layer's tolerance on the communication point */
#include "model_api.h"
#include "ppr.h"
#include "ppr_variables.h"
#include "sctm.h"
#include "sctm_variables.h"

#define MODEL_IDENTIFIER PPRController
#define MODEL_NAME "PPRController"
#define MODEL_GUID "{f2a86c7b-cfa0-4378-82d2-90fcbfe393f0}"
#define MODEL_DESCRIPTION \
    "Switching computed torque controller of the PPR manipulator (Udawatta et al. 2002) alone: " \
    "the carriage forces of the partly stable law of eq. (6)-(7) selected by an Integer input, " \
    "at the measured state (direct feedthrough, no state)"
#define MODEL_STOP_TIME 32.0
#define MODEL_STEP_SIZE 0.01

typedef struct {
    double time;
    SCTMSettings set;
    int controller;          /* input */
    double z[PPR_NZ];        /* inputs: the measured state */
    double F[PPR_M_U];       /* outputs: the active law's forces at z */
    double det;
} ModelData;

/* The measured state: PPRPlant's output names, Table 1's start state as start values.  The range
 * is that of a start state or goal: within it the law's arithmetic stays finite. */
#define CTRL_STATE_INPUT(X, id, i, start, u, desc) \
    X(id, #id, VT_REAL, CA_INPUT, VA_CONTINUOUS, IN_NONE, start, -PPR_MAX_STATE, PPR_MAX_STATE, u, z[i], "Measured state: " desc)

/* The robot's masses and the laws' parameters: the same rows as PPRSCTM's (no start state or
 * step: nothing is integrated). */
#define MODEL_VARIABLES(X) \
    PPR_MASS_VARIABLES(X, set.robot) \
    SCTM_LAW_VARIABLES(X) \
    X(controller, "controller", VT_INTEGER, CA_INPUT, VA_DISCRETE, IN_NONE, 1, 0, SCTM_N_LAWS, "", controller, "Active law: 1 = (x, y), 2 = (y, theta), 3 = (x, theta) controlled; 0 = actuators off") \
    PPR_STATE_ROWS(CTRL_STATE_INPUT, X) \
    X(fx, "fx", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "N", F[0], "Force on the X carriage of the active law at the measured state") \
    X(fy, "fy", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "N", F[1], "Force on the Y carriage of the active law at the measured state") \
    X(det_Mc, "det_Mc", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "", det, "det(Mc) of the active law at the measured state (0 for law 0)")

/* <ModelStructure>: the (output, input) pairs in which setting the input changes the output at
 * once, without a step.  A static controller: every output on every input. */
#define CTRL_ON_INPUTS(D, out) \
    D(out, controller) D(out, x) D(out, y) D(out, theta) D(out, vx) D(out, vy) D(out, omega)
#define MODEL_DIRECT_DEPENDENCIES(D) CTRL_ON_INPUTS(D, fx) CTRL_ON_INPUTS(D, fy) CTRL_ON_INPUTS(D, det_Mc)

#endif
