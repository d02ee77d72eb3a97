/* Writes a model's modelDescription.xml, for FMI 2.0 or FMI 3.0, from its config.h, so
 * that the variable table is the single declaration of names, value references, types,
 * start values, units and descriptions.  Built and run by CMake; SOURCE_FILES is the list
 * for <SourceFiles> (FMI 2.0) or buildDescription.xml (FMI 3.0).
 * Usage: gen_model_description OUT.xml
 *        gen_model_description --fmi3 OUT.xml BUILD.xml */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"

#ifndef SCTM_VERSION
#define SCTM_VERSION "dev"   /* the package version, from CMake */
#endif
#ifndef SOURCE_FILES
#error "define SOURCE_FILES as a space-separated list of the FMU's .c files"
#endif

#define STR2(x) #x
#define STR(x) STR2(x)

static const VarInfo VARIABLES[] = {MODEL_VARIABLES(MODEL_VAR_INFO)};
#define N_VARIABLES ((int)(sizeof VARIABLES / sizeof VARIABLES[0]))
enum { MODEL_VARIABLES(MODEL_VR_ENUM) N_VR };

/* The config's direct feedthrough, as value references (a sentinel ends the list). */
#define MODEL_DEPENDENCY(out, in) {VR_##out, VR_##in},
static const struct { int output, input; } DEPENDENCIES[] = {MODEL_DIRECT_DEPENDENCIES(MODEL_DEPENDENCY) {-1, -1}};

/* SI base-unit exponents of every unit the tables use. */
static const struct { const char *name; int kg, m, s, rad; } UNITS[] = {
    {"m", 0, 1, 0, 0},       {"m/s", 0, 1, -1, 0},   {"rad", 0, 0, 0, 1},
    {"rad/s", 0, 0, -1, 1},  {"N", 1, 1, -2, 0},     {"kg", 1, 0, 0, 0},
    {"kg.m2", 1, 2, 0, 0},   {"N.s/m", 1, 0, -1, 0}, {"N.m.s/rad", 1, 2, -1, -1},
    {"s", 0, 0, 1, 0},       {"1/s2", 0, 0, -2, 0},  {"1/s", 0, 0, -1, 0},
    {"m2", 0, 2, 0, 0},      {"rad2", 0, 0, 0, 2},   {"m2/s2", 0, 2, -2, 0},
    {"rad2/s2", 0, 0, -2, 2}, {"1", 0, 0, 0, 0},
    {"N2.s", 2, 2, -3, 0},   {"J", 1, 2, -2, 0},
};
#define N_UNITS ((int)(sizeof UNITS / sizeof UNITS[0]))

static const char *causality(Causality c) {
    return c == CA_PARAMETER ? "parameter" : c == CA_INPUT ? "input" : "output";
}
static const char *variability(Variability v) {
    return v == VA_FIXED ? "fixed" : v == VA_TUNABLE ? "tunable" : v == VA_DISCRETE ? "discrete" : "continuous";
}

/* Writes text as an XML attribute value. */
static void attr_text(FILE *f, const char *s) {
    for (; *s; s++) {
        switch (*s) {
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '&': fputs("&amp;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*s, f);
        }
    }
}

static int unit_used(const char *u) {
    for (int i = 0; i < N_VARIABLES; i++)
        if (strcmp(VARIABLES[i].unit, u) == 0) return 1;
    return 0;
}

static void number(FILE *f, const char *attr, double x, VarType t) {
    if (isnan(x)) return;
    if (t == VT_REAL) {
        /* the shortest text that reads back as the same double */
        char buf[32];
        for (int digits = 1; digits <= 17; digits++) {
            snprintf(buf, sizeof buf, "%.*g", digits, x);
            if (strtod(buf, NULL) == x) break;
        }
        fprintf(f, " %s=\"%s\"", attr, buf);
    }
    else if (t == VT_INTEGER) fprintf(f, " %s=\"%d\"", attr, (int)x);
    else fprintf(f, " %s=\"%s\"", attr, x != 0.0 ? "true" : "false");
}


/* Every unit a variable uses must have its base units here. */
static int units_known(void) {
    for (int i = 0; i < N_VARIABLES; i++) {
        int known = VARIABLES[i].unit[0] == '\0';
        for (int k = 0; k < N_UNITS; k++) known |= strcmp(VARIABLES[i].unit, UNITS[k].name) == 0;
        if (!known) {
            fprintf(stderr, "variable %s: unit '%s' has no base-unit entry in %s\n", VARIABLES[i].name,
                    VARIABLES[i].unit, __FILE__);
            return 0;
        }
    }
    return 1;
}

static void header(FILE *f, const char *version, const char *token_attr) {
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    fprintf(f, "<fmiModelDescription fmiVersion=\"%s\" modelName=\"%s\" %s=\"%s\"\n", version, MODEL_NAME,
            token_attr, MODEL_GUID);
    fprintf(f, "  description=\"");
    attr_text(f, MODEL_DESCRIPTION);
    fprintf(f, "\"\n");
    fprintf(f, "  generationTool=\"sctm-cosim " SCTM_VERSION " gen_model_description\" variableNamingConvention=\"structured\"");
}

/* UnitDefinitions, LogCategories and DefaultExperiment: the same in both versions. */
static void units_categories_experiment(FILE *f, const char *error_status) {
    fprintf(f, "  <UnitDefinitions>\n");
    for (int k = 0; k < N_UNITS; k++) {
        if (!unit_used(UNITS[k].name)) continue;
        fprintf(f, "    <Unit name=\"%s\"><BaseUnit", UNITS[k].name);
        if (UNITS[k].kg) fprintf(f, " kg=\"%d\"", UNITS[k].kg);
        if (UNITS[k].m) fprintf(f, " m=\"%d\"", UNITS[k].m);
        if (UNITS[k].s) fprintf(f, " s=\"%d\"", UNITS[k].s);
        if (UNITS[k].rad) fprintf(f, " rad=\"%d\"", UNITS[k].rad);
        fprintf(f, "/></Unit>\n");
    }
    fprintf(f, "  </UnitDefinitions>\n");
    fprintf(f, "  <LogCategories>\n");
    fprintf(f, "    <Category name=\"logStatusError\" description=\"Why a call returned %s (always logged)\"/>\n",
            error_status);
    fprintf(f, "    <Category name=\"logStatusWarning\" description=\"Warnings\"/>\n");
    fprintf(f, "    <Category name=\"logCalls\" description=\"Every FMI call\"/>\n");
    fprintf(f, "  </LogCategories>\n");
    fprintf(f, "  <DefaultExperiment startTime=\"0\" stopTime=\"%g\" stepSize=\"%g\"/>\n", MODEL_STOP_TIME,
            MODEL_STEP_SIZE);
}

static void variable_attributes(FILE *f, const VarInfo *v) {
    fprintf(f, " causality=\"%s\" variability=\"%s\"", causality(v->causality), variability(v->variability));
    if (v->initial == IN_EXACT) fprintf(f, " initial=\"exact\"");
    else if (v->initial == IN_CALCULATED) fprintf(f, " initial=\"calculated\"");
}

static void value_attributes(FILE *f, const VarInfo *v) {
    if (v->type == VT_REAL && v->unit[0]) fprintf(f, " unit=\"%s\"", v->unit);
    if (v->type != VT_BOOLEAN) {
        number(f, "min", v->min, v->type);
        number(f, "max", v->max, v->type);
    }
    number(f, "start", v->start, v->type);
}

/* The direct dependencies of output i, as FMI 2.0 indices (base 1) or FMI 3.0 value references. */
static void dependencies(FILE *f, int i, int base) {
    fprintf(f, " dependencies=\"");
    const char *sep = "";
    for (int k = 0; DEPENDENCIES[k].output >= 0; k++) {
        if (DEPENDENCIES[k].output != i) continue;
        fprintf(f, "%s%d", sep, DEPENDENCIES[k].input + base);
        sep = " ";
    }
    fprintf(f, "\"");
}

/* One line per C file of SOURCE_FILES, from ``line`` (a format with one %s): <SourceFiles> of
 * FMI 2.0 and buildDescription.xml of FMI 3.0 list the same files. */
static void source_files(FILE *f, const char *line) {
    char list[] = SOURCE_FILES;
    for (char *tok = strtok(list, " "); tok; tok = strtok(NULL, " ")) fprintf(f, line, tok);
}

static int write_fmi2(FILE *f) {
    header(f, "2.0", "guid");
    fprintf(f, "\n  numberOfEventIndicators=\"0\">\n");
    fprintf(f, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\"\n",
            STR(MODEL_IDENTIFIER));
    fprintf(f, "    canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" canNotUseMemoryManagementFunctions=\"false\"\n");
    fprintf(f, "    canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\"\n");
    fprintf(f, "    canBeInstantiatedOnlyOncePerProcess=\"false\" providesDirectionalDerivative=\"false\">\n");
    fprintf(f, "    <SourceFiles>\n");
    source_files(f, "      <File name=\"%s\"/>\n");
    fprintf(f, "    </SourceFiles>\n  </CoSimulation>\n");
    units_categories_experiment(f, "fmi2Error");
    fprintf(f, "  <ModelVariables>\n");
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        fprintf(f, "    <!-- %d --><ScalarVariable name=\"%s\" valueReference=\"%d\" description=\"", i + 1,
                v->name, i);
        attr_text(f, v->description);
        fprintf(f, "\"\n     ");
        variable_attributes(f, v);
        fprintf(f, ">\n      <%s", v->type == VT_REAL ? "Real" : v->type == VT_INTEGER ? "Integer" : "Boolean");
        value_attributes(f, v);
        fprintf(f, "/>\n    </ScalarVariable>\n");
    }
    fprintf(f, "  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    for (int i = 0; i < N_VARIABLES; i++) {   /* each output's direct dependencies ("": none) */
        if (VARIABLES[i].causality != CA_OUTPUT) continue;
        fprintf(f, "      <Unknown index=\"%d\"", i + 1);
        dependencies(f, i, 1);
        fprintf(f, "/>\n");
    }
    fprintf(f, "    </Outputs>\n    <InitialUnknowns>\n");
    for (int i = 0; i < N_VARIABLES; i++)
        if (VARIABLES[i].causality == CA_OUTPUT) fprintf(f, "      <Unknown index=\"%d\"/>\n", i + 1);
    fprintf(f, "    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    return 0;
}

/* FMI 3.0: the same variables and value references, plus the independent variable time
 * (value reference N_VARIABLES, after the table's rows; see fmi3_layer.c). */
static int write_fmi3(FILE *f) {
    header(f, "3.0", "instantiationToken");
    fprintf(f, ">\n");
    fprintf(f, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\"\n",
            STR(MODEL_IDENTIFIER));
    fprintf(f, "    canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" canBeInstantiatedOnlyOncePerProcess=\"false\"\n");
    fprintf(f, "    providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\"\n");
    fprintf(f, "    providesPerElementDependencies=\"false\" maxOutputDerivativeOrder=\"0\"\n");
    fprintf(f, "    providesIntermediateUpdate=\"false\" mightReturnEarlyFromDoStep=\"false\"\n");
    fprintf(f, "    canReturnEarlyAfterIntermediateUpdate=\"false\" hasEventMode=\"false\"/>\n");
    units_categories_experiment(f, "fmi3Error");
    fprintf(f, "  <ModelVariables>\n");
    fprintf(f, "    <Float64 name=\"time\" valueReference=\"%d\" causality=\"independent\" variability=\"continuous\""
            " description=\"Simulation time\"/>\n", N_VARIABLES);
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        fprintf(f, "    <%s name=\"%s\" valueReference=\"%d\" description=\"",
                v->type == VT_REAL ? "Float64" : v->type == VT_INTEGER ? "Int32" : "Boolean", v->name, i);
        attr_text(f, v->description);
        fprintf(f, "\"\n     ");
        variable_attributes(f, v);
        value_attributes(f, v);
        fprintf(f, "/>\n");
    }
    fprintf(f, "  </ModelVariables>\n  <ModelStructure>\n");
    for (int i = 0; i < N_VARIABLES; i++) {   /* each output's direct dependencies ("": none) */
        if (VARIABLES[i].causality != CA_OUTPUT) continue;
        fprintf(f, "    <Output valueReference=\"%d\"", i);
        dependencies(f, i, 0);
        fprintf(f, "/>\n");
    }
    for (int i = 0; i < N_VARIABLES; i++)
        if (VARIABLES[i].causality == CA_OUTPUT) fprintf(f, "    <InitialUnknown valueReference=\"%d\"/>\n", i);
    fprintf(f, "  </ModelStructure>\n</fmiModelDescription>\n");
    return 0;
}

/* FMI 3.0's sources/buildDescription.xml: the C files to compile, as <SourceFiles> in FMI 2.0. */
static int write_build_description(FILE *f) {
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiBuildDescription fmiVersion=\"3.0\">\n");
    fprintf(f, "  <BuildConfiguration modelIdentifier=\"%s\">\n    <SourceFileSet language=\"C99\">\n",
            STR(MODEL_IDENTIFIER));
    source_files(f, "      <SourceFile name=\"%s\"/>\n");
    fprintf(f, "    </SourceFileSet>\n    <Library name=\"m\"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n");
    return 0;
}

static int write_file(const char *path, int (*writer)(FILE *)) {
    FILE *f = fopen(path, "w");
    if (!f) {
        perror(path);
        return 1;
    }
    const int rc = writer(f);
    return fclose(f) == 0 ? rc : 1;
}

int main(int argc, char **argv) {
    const int fmi3 = argc == 4 && strcmp(argv[1], "--fmi3") == 0;
    if (argc != 2 && !fmi3) {
        fprintf(stderr, "usage: %s OUT.xml | %s --fmi3 OUT.xml BUILD.xml\n", argv[0], argv[0]);
        return 2;
    }
    if (!units_known()) return 1;
    if (!fmi3) return write_file(argv[1], write_fmi2);
    return write_file(argv[2], write_fmi3) || write_file(argv[3], write_build_description);
}
