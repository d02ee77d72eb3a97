/* Parameter checks shared by the PPR models. */
#ifndef PPR_CHECKS_H
#define PPR_CHECKS_H

#include <stddef.h>
#include "ppr.h"

/* 0 if the robot parameters make M(q) positive definite and damping is
 * non-negative; else writes the reason and the fix to msg. */
int ppr_check_params(const PPRParams *p, char *msg, size_t msg_len);

#endif
