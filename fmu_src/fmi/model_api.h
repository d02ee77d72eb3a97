/* What a model gives the shared FMI layer (fmi_core.c under fmi2_layer.c and fmi3_layer.c) and the
 * modelDescription generator.  A model is a config.h (ModelData, the
 * variable table, identity, and PPR_TIME_EPS, the layer's tolerance on the
 * communication point) plus a model.c implementing the hooks of
 * model_hooks.h.
 *
 * The variable table is the one place where variables are declared:
 *   X(id, "name", type, causality, variability, initial, start, min, max,
 *     "unit", field, "description")
 * The value reference of a variable is its row number; `field` is the
 * ModelData member that holds it. */
#ifndef MODEL_API_H
#define MODEL_API_H

#include <math.h>
#include <stddef.h>

typedef enum { VT_REAL, VT_INTEGER, VT_BOOLEAN } VarType;
typedef enum { CA_PARAMETER, CA_INPUT, CA_OUTPUT } Causality;
typedef enum { VA_FIXED, VA_TUNABLE, VA_DISCRETE, VA_CONTINUOUS } Variability;
typedef enum { IN_EXACT, IN_CALCULATED, IN_NONE } Initial;

typedef struct {
    const char *name;
    VarType type;
    Causality causality;
    Variability variability;
    Initial initial;
    double start, min, max;     /* NAN where there is none */
    const char *unit;           /* "" for none */
    size_t offset;              /* of the value in ModelData */
    const char *description;
} VarInfo;

#define NONE NAN

#define MODEL_VR_ENUM(id, name, type, cau, var, ini, start, min, max, unit, field, desc) VR_##id,
#define MODEL_VAR_INFO(id, name, type, cau, var, ini, start, min, max, unit, field, desc) \
    {name, type, cau, var, ini, start, min, max, unit, offsetof(ModelData, field), desc},

#endif
