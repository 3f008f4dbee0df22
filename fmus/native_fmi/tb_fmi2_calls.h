/*
 * The FMI 2.0 functions that are the same in both native FMUs, defined in the translation unit of
 * the FMU's fmi2.c (which includes this file once, after its Instance type and CHECK_INSTANCE),
 * so that FMI2_FUNCTION_PREFIX and FMI2_Export apply to them as to the rest of fmi2.c (the FMI 3.0
 * build compiles them as static tb2_fmi2... functions).
 *
 * Needs from the includer: `Instance`, a struct whose first member `host` is a TbHost and whose
 * `d.r` is the table of values (doubles indexed by value reference; Integer variables are whole
 * numbers in it), TABLE (the TbTable of it), CHECK_INSTANCE(c), which declares `inst` and returns
 * fmi2Error unless it is live, and the FMU's hooks of the get/set skeleton:
 *   int parameters_settable(const Instance *)  1 while parameters may be set;
 *   fmi2Status refresh_outputs(Instance *)     before Reals are read: recompute the outputs that
 *                                              depend on values set since (fmi2OK, or an error);
 *   void values_set(Instance *, vr, nvr)       after vr[0..nvr) were written.
 */
#ifndef TB_FMI2_CALLS_H
#define TB_FMI2_CALLS_H

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_INSTANCE(c);
    (void)nCategories;
    (void)categories;
    inst->host.logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* ---- values: one table of doubles indexed by value reference ----------------------------- */

/* Read vr[0..nvr) into value[] (doubles, or fmi2Integer for Integer variables) after the checks
 * and, for Reals, the FMU's refresh_outputs (outputs that depend on what was set since). */
static fmi2Status get_values(Instance *inst, const char *call, const fmi2ValueReference vr[],
                             size_t nvr, void *value, int integer) {
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (tb_refused_get(&inst->host, &TABLE, call, vr, nvr, value, integer)) return fmi2Error;
    if (integer) {
        for (i = 0; i < nvr; i++) ((fmi2Integer *)value)[i] = (fmi2Integer)inst->d.r[vr[i]];
    } else {
        fmi2Status status = refresh_outputs(inst);
        if (status != fmi2OK) return status;
        for (i = 0; i < nvr; i++) ((fmi2Real *)value)[i] = inst->d.r[vr[i]];
    }
    return fmi2OK;
}

/* Write value[] to vr[0..nvr) after the checks (a refused call changes nothing), then tell the
 * FMU (values_set). */
static fmi2Status set_values(Instance *inst, const char *call, const fmi2ValueReference vr[],
                             size_t nvr, const void *value, int integer) {
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (tb_refused_set(&inst->host, &TABLE, call, vr, nvr, value, integer,
                       parameters_settable(inst)))
        return fmi2Error;
    for (i = 0; i < nvr; i++)
        inst->d.r[vr[i]] = integer ? (double)((const fmi2Integer *)value)[i]
                                   : ((const fmi2Real *)value)[i];
    values_set(inst, vr, nvr);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CHECK_INSTANCE(c);
    return get_values(inst, "fmi2GetReal", vr, nvr, value, 0);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    return set_values(inst, "fmi2SetReal", vr, nvr, value, 0);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    return get_values(inst, "fmi2GetInteger", vr, nvr, value, 1);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    return set_values(inst, "fmi2SetInteger", vr, nvr, value, 1);
}

/* ---- the types neither FMU has ---------------------------------------------------------- */

static fmi2Status no_such_type(Instance *inst, const char *kind, size_t nvr,
                               const fmi2ValueReference vr[]) {
    if (nvr == 0) return fmi2OK;
    return tb_error(&inst->host, "this FMU has no %s variables (value reference %u)", kind,
                    vr ? (unsigned)vr[0] : 0u);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "Boolean", nvr, vr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "String", nvr, vr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "Boolean", nvr, vr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "String", nvr, vr);
}

/* ---- state ------------------------------------------------------------------------------ */

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return tb_error(&inst->host, "fmi2GetDirectionalDerivative is not provided "
                    "(providesDirectionalDerivative is false)");
}

/* ---- co-simulation ---------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return tb_error(&inst->host, "fmi2SetRealInputDerivatives: the FMU does not interpolate "
                    "inputs (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return tb_error(&inst->host, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE(c);
    return tb_error(&inst->host, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_INSTANCE(c);
    (void)inst; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c);
    (void)inst; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_INSTANCE(c);
    (void)inst; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c);
    (void)inst;
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_INSTANCE(c);
    (void)inst; (void)s; (void)value;
    return fmi2Discard;
}

#endif
