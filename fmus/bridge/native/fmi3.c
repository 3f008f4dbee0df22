/*
 * FMI 3.0 Co-Simulation interface of the native Bridge FMU: the FMI 2.0 plumbing (fmi2.c, over
 * the same model.c) compiled into this translation unit as static functions tb2_fmi2..., and the
 * FMI 3.0 functions of fmi3_over_fmi2.h over them. Only the FMI 3.0 functions are exported; the
 * Integer parameters n_spans, n_elements and n_modes are Int32.
 */
#define FMI2_FUNCTION_PREFIX tb2_
#define FMI2_Export static
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-function" /* FMI 2.0 functions FMI 3.0 does not call */
#endif
#include "fmi2.c"

#define TB3_N_VARS TB_N_VARS
#define TB3_NAME(i) TB_VAR_NAMES[i]
#define TB3_IS_INT(i) TB_VAR_INTEGER[i]
#define TB3_WHAT "the native bridge"
#include "fmi3_over_fmi2.h"
