/* Generic variable metadata of an FMU (FMI 2.0). The per-model table of these is generated
 * from the Python variable table (gearfmu/fmi/variables.py) into model_variables.h. */
#ifndef FMU_TYPES_H
#define FMU_TYPES_H

typedef enum { FMU_REAL, FMU_INTEGER, FMU_BOOLEAN, FMU_STRING } fmuType;

typedef enum {
    FMU_PARAMETER, FMU_CALCULATEDPARAMETER, FMU_INPUT, FMU_OUTPUT, FMU_LOCAL, FMU_INDEPENDENT
} fmuCausality;

typedef enum { FMU_CONSTANT, FMU_FIXED, FMU_TUNABLE, FMU_DISCRETE, FMU_CONTINUOUS } fmuVariability;

typedef enum {
    FMU_INITIAL_NONE, FMU_INITIAL_EXACT, FMU_INITIAL_APPROX, FMU_INITIAL_CALCULATED
} fmuInitial;

typedef struct {
    unsigned int vr;
    fmuType type;
    fmuCausality causality;
    fmuVariability variability;
    fmuInitial initial;
    const char *name;
    double start;             /* numeric start value (Integer/Boolean stored as double) */
    const char *start_string; /* start value of a String variable, else NULL */
    int has_min;
    double min;               /* min and max are inclusive, as in FMI */
    int has_max;
    double max;
} fmuVariable;

#endif /* FMU_TYPES_H */
