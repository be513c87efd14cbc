/*
 * FMI 2.0 co-simulation wrapper of the wmpc-fmi vehicle plant.
 *
 * Hand-written for wmpc-fmi. It follows the structure the FMI 2.0.4 standard prescribes for a
 * co-simulation slave (section 4 and the state machine of figure 8): an instance struct owned by the
 * FMU, a serialisable block that holds everything an FMU state must restore, and one checked entry
 * per API function. The numerics live in the CasADi-generated plant step (PLANT_STEP, one fixed step
 * of FMU_DT seconds with RK4 sub-steps); this file only stores variables, converts units, checks
 * arguments and steps time.
 *
 * Everything that differs between FMU variants (GUID, names used in messages, unit factors, start
 * values, bounds) comes from the generated header fmu_config.h, so the SI FMU and e.g. a km/h-degree
 * variant are built from these same sources.
 *
 * Variables are one flat array v[] indexed by value reference (SI units inside):
 *   v[0] time | inputs | states | derived outputs | parameters | initial states
 * The FMU value of variable i is  (v[i] - fmu_offset[i]) / fmu_factor[i].
 */

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_config.h"
#include PLANT_STEP_HEADER
#if FMU_HAS_PERTURB
#include "plant_perturb.h"
#endif

#define LOG_BUF 1024

typedef enum {
    MODE_INSTANTIATED = 0,
    MODE_INIT,
    MODE_STEP,
    MODE_TERMINATED,
    MODE_ERROR
} Mode;

/* Everything an FMU state restores. Plain data only, so it can be copied and serialised bytewise. */
typedef struct {
    char guid[64];
    int mode;
    long long n_steps;   /* steps since t_start; time = t_start + n_steps * FMU_DT (no drift) */
    double t_start;
    double v[FMU_NV];
#if FMU_HAS_PERTURB
    pp_actuators act; /* the actuators (plant_perturb.h): constants fixed at initialisation, delay ring, lag */
#endif
} PlantData;

typedef struct {
    PlantData d;
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    /* work arrays of the generated functions */
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    double x_next[FMU_NX];
    double derived[FMU_ND];
} Instance;

static const char *mode_names[] = {"instantiated", "initializationMode", "stepMode", "terminated", "error"};

/* ---------------------------------------------------------------- memory and logging */

static void *fmu_alloc(const fmi2CallbackFunctions *cb, size_t n, size_t size) {
    if (cb && cb->allocateMemory) return cb->allocateMemory(n, size);
    return calloc(n, size);
}

static void fmu_free(const fmi2CallbackFunctions *cb, void *p) {
    if (!p) return;
    if (cb && cb->freeMemory) cb->freeMemory(p);
    else free(p);
}

/* The logger's message is a printf format: pass the formatted text with '%' doubled. */
static void log_to(const fmi2CallbackFunctions *cb, const char *name, int logging_on, fmi2Status status,
                   const char *category, const char *fmt, va_list ap) {
    char raw[LOG_BUF], esc[2 * LOG_BUF];
    size_t i, j = 0;
    if (!cb || !cb->logger) return;
    if (status == fmi2OK && !logging_on) return;
    vsnprintf(raw, sizeof raw, fmt, ap);
    for (i = 0; raw[i] && j < sizeof esc - 2; i++) {
        if (raw[i] == '%') esc[j++] = '%';
        esc[j++] = raw[i];
    }
    esc[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category, esc);
}

static void log_msg(Instance *inst, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    const char *cat = status == fmi2OK ? "logAll" : (status == fmi2Warning ? "logStatusWarning" : "logStatusError");
    va_start(ap, fmt);
    log_to(&inst->cb, inst->name, inst->logging_on, status, cat, fmt, ap);
    va_end(ap);
}

/* The single exit for failures: log why and return fmi2Error. The instance stays usable. */
static fmi2Status fail(Instance *inst, const char *fn, const char *fmt, ...) {
    char buf[LOG_BUF];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    log_msg(inst, fmi2Error, "%s: %s", fn, buf);
    return fmi2Error;
}

#define CHECK_INSTANCE(c) \
    if (!(c)) return fmi2Error; \
    Instance *inst = (Instance *)(c)

static int mode_in(const Instance *inst, unsigned mask) { return (mask >> inst->d.mode) & 1u; }
#define M(mode) (1u << (mode))

#define REQUIRE_MODE(fn, mask) \
    if (!mode_in(inst, (mask))) return fail(inst, fn, "not allowed in %s", mode_names[inst->d.mode])

/* ---------------------------------------------------------------- model */

static void reset_data(Instance *inst) {
    PlantData *d = &inst->d;
    memset(d, 0, sizeof *d);
    strncpy(d->guid, FMU_GUID, sizeof d->guid - 1);
    d->mode = MODE_INSTANTIATED;
    memcpy(d->v, fmu_start, sizeof d->v);
}

/* derived outputs at the current state for the current inputs */
static int eval_derived(Instance *inst) {
    inst->arg[0] = inst->d.v + FMU_VR_X;
    inst->arg[1] = inst->d.v + FMU_VR_U;
    inst->arg[2] = inst->d.v + FMU_VR_P;
    inst->res[0] = inst->d.v + FMU_VR_D;
    return PLANT_DERIVED(inst->arg, inst->res, inst->iw, inst->w, 0);
}


/* before stepMode the states are the initial states */
static void update_initial(Instance *inst) {
    memcpy(inst->d.v + FMU_VR_X, inst->d.v + FMU_VR_X0, FMU_NX * sizeof(double));
    inst->d.v[0] = inst->d.t_start;
    eval_derived(inst);
#if FMU_HAS_PERTURB
    pp_init(&inst->d.act, inst->d.v + FMU_VR_PT, inst->d.v + FMU_VR_UA);
    pp_measure(inst->d.v + FMU_VR_PT, 0, inst->d.v + FMU_VR_X, inst->d.v + FMU_VR_XM);
#endif
}

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* ---------------------------------------------------------------- inquiry, instantiation */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i;
    CHECK_INSTANCE(c);
    inst->logging_on = loggingOn ? 1 : 0;
    for (i = 0; i < nCategories; i++) {
        const char *cat = categories ? categories[i] : NULL;
        if (!cat || (strcmp(cat, "logAll") && strcmp(cat, "logStatusError") && strcmp(cat, "logStatusWarning")))
            return fail(inst, "fmi2SetDebugLogging", "unknown log category '%s' (valid: logAll, logStatusWarning, "
                        "logStatusError)", cat ? cat : "(null)");
    }
    return fmi2OK;
}

static void instantiate_error(const fmi2CallbackFunctions *cb, fmi2String name, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_to(cb, name, 1, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    casadi_int n_arg, n_res, n_iw, n_w, a2, r2, i2, w2;
    (void)fmuResourceLocation;
    (void)visible;
    if (fmuType != fmi2CoSimulation) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: %s supports co-simulation only", FMU_MODEL_NAME);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: GUID '%s' does not match '%s'",
                          fmuGUID ? fmuGUID : "(null)", FMU_GUID);
        return NULL;
    }
    inst = (Instance *)fmu_alloc(functions, 1, sizeof(Instance));
    if (!inst) return NULL;
    if (functions) inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    if (!instanceName) instanceName = FMU_MODEL_NAME;
    inst->name = (char *)fmu_alloc(functions, strlen(instanceName) + 1, 1);
    if (inst->name) strcpy(inst->name, instanceName);
    PLANT_STEP_WORK(&n_arg, &n_res, &n_iw, &n_w);
    PLANT_DERIVED_WORK(&a2, &r2, &i2, &w2);
    if (a2 > n_arg) n_arg = a2;
    if (r2 > n_res) n_res = r2;
    if (i2 > n_iw) n_iw = i2;
    if (w2 > n_w) n_w = w2;
    inst->arg = (const casadi_real **)fmu_alloc(functions, (size_t)n_arg + 1, sizeof(casadi_real *));
    inst->res = (casadi_real **)fmu_alloc(functions, (size_t)n_res + 1, sizeof(casadi_real *));
    inst->iw = (casadi_int *)fmu_alloc(functions, (size_t)n_iw + 1, sizeof(casadi_int));
    inst->w = (casadi_real *)fmu_alloc(functions, (size_t)n_w + 1, sizeof(casadi_real));
    if (!inst->name || !inst->arg || !inst->res || !inst->iw || !inst->w) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: out of memory");
        fmi2FreeInstance(inst);
        return NULL;
    }
    reset_data(inst);
    log_msg(inst, fmi2OK, "instantiated %s (dt = %g s)", FMU_MODEL_NAME, FMU_DT);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    fmi2CallbackFunctions cb;
    if (!inst) return;
    cb = inst->cb;
    fmu_free(&cb, (void *)inst->arg);
    fmu_free(&cb, inst->res);
    fmu_free(&cb, inst->iw);
    fmu_free(&cb, inst->w);
    fmu_free(&cb, inst->name);
    fmu_free(&cb, inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_INSTANCE(c);
    (void)toleranceDefined;
    (void)tolerance;
    REQUIRE_MODE("fmi2SetupExperiment", M(MODE_INSTANTIATED));
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment", "startTime %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(inst, "fmi2SetupExperiment", "stopTime %g < startTime %g", stopTime, startTime);
    inst->d.t_start = startTime;
    inst->d.v[0] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    REQUIRE_MODE("fmi2EnterInitializationMode", M(MODE_INSTANTIATED));
    inst->d.mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    REQUIRE_MODE("fmi2ExitInitializationMode", M(MODE_INIT));
    update_initial(inst);
    if (!all_finite(inst->d.v, FMU_NV))
        return fail(inst, "fmi2ExitInitializationMode", "initial outputs are not finite; check the parameters");
    inst->d.n_steps = 0;
    inst->d.mode = MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    REQUIRE_MODE("fmi2Terminate", M(MODE_STEP) | M(MODE_ERROR));
    inst->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE(c);
    reset_data(inst);
    return fmi2OK;
}

/* ---------------------------------------------------------------- getting and setting values */

static fmi2Status check_vrs(Instance *inst, const char *fn, const fmi2ValueReference vr[], size_t nvr) {
    size_t i;
    if (nvr > 0 && !vr) return fail(inst, fn, "vr is NULL");
    for (i = 0; i < nvr; i++)
        if (vr[i] >= FMU_NV)
            return fail(inst, fn, "unknown value reference %u (valid: 0..%d)", vr[i], FMU_NV - 1);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (check_vrs(inst, "fmi2GetReal", vr, nvr) != fmi2OK) return fmi2Error;
    if (nvr > 0 && !value) return fail(inst, "fmi2GetReal", "value is NULL");
    if (mode_in(inst, M(MODE_INSTANTIATED) | M(MODE_INIT))) update_initial(inst);
    for (i = 0; i < nvr; i++) value[i] = (inst->d.v[vr[i]] - fmu_offset[vr[i]]) / fmu_factor[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    REQUIRE_MODE("fmi2SetReal", M(MODE_INSTANTIATED) | M(MODE_INIT) | M(MODE_STEP));
    if (check_vrs(inst, "fmi2SetReal", vr, nvr) != fmi2OK) return fmi2Error;
    if (nvr > 0 && !value) return fail(inst, "fmi2SetReal", "value is NULL");
    /* 1. check every value first: a rejected call changes nothing */
    for (i = 0; i < nvr; i++) {
        unsigned k = vr[i];
        double si = fmu_factor[k] * value[i] + fmu_offset[k];
        if (fmu_kind[k] != 'i' && fmu_kind[k] != 'p')
            return fail(inst, "fmi2SetReal", "%s (vr %u) is not an input or parameter", fmu_name[k], k);
        if (fmu_kind[k] == 'p' && inst->d.mode == MODE_STEP)
            return fail(inst, "fmi2SetReal", "%s (vr %u) is a fixed parameter; set it before "
                        "fmi2ExitInitializationMode or after fmi2Reset", fmu_name[k], k);
        if (!isfinite(value[i]) || !isfinite(si))
            return fail(inst, "fmi2SetReal", "%s = %g is not finite; value not set", fmu_name[k], value[i]);
        /* the range declared in modelDescription.xml, in the same FMU units and digits */
        if (!(value[i] >= fmu_min[k] && value[i] <= fmu_max[k]))
            return fail(inst, "fmi2SetReal", "%s = %.10g is outside its range [%.10g, %.10g]; value not set",
                        fmu_name[k], value[i], fmu_min[k], fmu_max[k]);
#if FMU_HAS_PERTURB
        if ((int)k == FMU_VR_SEED && si != floor(si))
            return fail(inst, "fmi2SetReal", "%s = %.17g is not a whole number; value not set", fmu_name[k], value[i]);
#endif
    }
    /* 2. store in SI */
    for (i = 0; i < nvr; i++) inst->d.v[vr[i]] = fmu_factor[vr[i]] * value[i] + fmu_offset[vr[i]];
    return fmi2OK;
}

/* this FMU has Real variables only */
#define NO_VARIABLES_OF_TYPE(fn, type)                                                              \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[]) {      \
        CHECK_INSTANCE(c);                                                                          \
        (void)vr;                                                                                   \
        (void)value;                                                                                \
        if (nvr == 0) return fmi2OK;                                                                \
        return fail(inst, #fn, "unknown value reference %u (this FMU has Real variables only)",    \
                    vr ? vr[0] : 0u);                                                               \
    }

NO_VARIABLES_OF_TYPE(fmi2GetInteger, fmi2Integer)
NO_VARIABLES_OF_TYPE(fmi2GetBoolean, fmi2Boolean)
NO_VARIABLES_OF_TYPE(fmi2GetString, fmi2String)
NO_VARIABLES_OF_TYPE(fmi2SetInteger, const fmi2Integer)
NO_VARIABLES_OF_TYPE(fmi2SetBoolean, const fmi2Boolean)
NO_VARIABLES_OF_TYPE(fmi2SetString, const fmi2String)

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return fail(inst, "fmi2GetFMUstate", "FMUstate is NULL");
    if (!*FMUstate) {
        *FMUstate = fmu_alloc(&inst->cb, 1, sizeof(PlantData));
        if (!*FMUstate) return fail(inst, "fmi2GetFMUstate", "out of memory");
    }
    memcpy(*FMUstate, &inst->d, sizeof(PlantData));
    return fmi2OK;
}

static fmi2Status restore(Instance *inst, const char *fn, const PlantData *d) {
    if (strncmp(d->guid, FMU_GUID, sizeof d->guid) != 0)
        return fail(inst, fn, "state belongs to another FMU (GUID %.40s)", d->guid);
    if (d->mode < MODE_INSTANTIATED || d->mode > MODE_ERROR) return fail(inst, fn, "corrupt state (mode %d)", d->mode);
    memcpy(&inst->d, d, sizeof(PlantData));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return fail(inst, "fmi2SetFMUstate", "FMUstate is NULL");
    return restore(inst, "fmi2SetFMUstate", (const PlantData *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return fmi2OK;
    fmu_free(&inst->cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c);
    (void)FMUstate;
    if (!size) return fail(inst, "fmi2SerializedFMUstateSize", "size is NULL");
    *size = sizeof(PlantData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    CHECK_INSTANCE(c);
    if (!FMUstate || !serializedState) return fail(inst, "fmi2SerializeFMUstate", "NULL argument");
    if (size < sizeof(PlantData))
        return fail(inst, "fmi2SerializeFMUstate", "buffer of %zu bytes < %zu", size, sizeof(PlantData));
    memcpy(serializedState, FMUstate, sizeof(PlantData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    PlantData tmp;
    CHECK_INSTANCE(c);
    if (!serializedState || !FMUstate) return fail(inst, "fmi2DeSerializeFMUstate", "NULL argument");
    if (size != sizeof(PlantData))
        return fail(inst, "fmi2DeSerializeFMUstate", "serialized state has %zu bytes, expected %zu", size,
                    sizeof(PlantData));
    memcpy(&tmp, serializedState, sizeof tmp);
    if (strncmp(tmp.guid, FMU_GUID, sizeof tmp.guid) != 0)
        return fail(inst, "fmi2DeSerializeFMUstate", "state belongs to another FMU (GUID %.40s)", tmp.guid);
    if (!*FMUstate) {
        *FMUstate = fmu_alloc(&inst->cb, 1, sizeof(PlantData));
        if (!*FMUstate) return fail(inst, "fmi2DeSerializeFMUstate", "out of memory");
    }
    memcpy(*FMUstate, &tmp, sizeof tmp);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(inst, "fmi2GetDirectionalDerivative", "not provided (providesDirectionalDerivative=false)");
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(inst, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(inst, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

/* Time policy (docs/fmu.md). The plant advances in whole fixed steps and keeps its time as a step count,
 * so its time is always t_start + n_steps * FMU_DT, whatever the importer's floating-point time does.
 * A communicationStepSize within STEP_RTOL (relative to the step and at least to FMU_DT) of a whole
 * number n of fixed steps is taken as n steps; n = 0 is the leftover of an importer that steps to a time
 * (e.g. 1e-14 s at the end of 10 s of t += 0.02) and does nothing. The importer's
 * currentCommunicationPoint must be the FMU's time within the same kind of rounding. */
#define STEP_RTOL 1e-9

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double *v, x_save[FMU_NX], d_save[FMU_ND], u_in[FMU_NU];
#if FMU_HAS_PERTURB
    PlantData d_before;
#endif
    double now, h = communicationStepSize, tol;
    long long n, k;
    int i;
    CHECK_INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_MODE("fmi2DoStep", M(MODE_STEP));
    v = inst->d.v;
    now = inst->d.t_start + (double)inst->d.n_steps * FMU_DT;
    /* 1. the communication step must be a whole number n >= 0 of plant steps (within rounding),
     *    starting where the last ended (within rounding) */
    if (!isfinite(h) || !isfinite(currentCommunicationPoint))
        return fail(inst, "fmi2DoStep", "currentCommunicationPoint %g and communicationStepSize %g must be finite",
                    currentCommunicationPoint, h);
    tol = STEP_RTOL * fmax(fabs(h), FMU_DT);
    n = h > 0 ? llround(h / FMU_DT) : 0;
    if (fabs((double)n * FMU_DT - h) > tol)
        return fail(inst, "fmi2DoStep", "communicationStepSize %.17g is not a whole multiple of the fixed step %g s "
                    "(within %g s); nothing was done", h, FMU_DT, tol);
    if (fabs(currentCommunicationPoint - now) > fmax(1e-6 * FMU_DT, STEP_RTOL * fabs(now)))
        return fail(inst, "fmi2DoStep", "currentCommunicationPoint %.17g does not match the FMU time %.17g",
                    currentCommunicationPoint, now);
    if (n == 0) return fmi2OK; /* a step within rounding of zero */
    if (!all_finite(v + FMU_VR_U, FMU_NU)) return fail(inst, "fmi2DoStep", "inputs are not finite");
    memcpy(x_save, v + FMU_VR_X, sizeof x_save);
    memcpy(d_save, v + FMU_VR_D, sizeof d_save);
    memcpy(u_in, v + FMU_VR_U, sizeof u_in);
#if FMU_HAS_PERTURB
    memcpy(&d_before, &inst->d, sizeof d_before); /* the actuators' state too, for a failed step */
#endif
    /* 2. n plant steps (each behind the actuators, with the request held); on failure restore the state so the
     *    importer may retry or reset */
    for (k = 0; k < n; k++) {
        const double *u = u_in;
#if FMU_HAS_PERTURB
        pp_actuate(&inst->d.act, u_in, v + FMU_VR_UA);
        u = v + FMU_VR_UA;
#endif
        inst->arg[0] = v + FMU_VR_X;
        inst->arg[1] = u;
        inst->arg[2] = v + FMU_VR_P;
        inst->res[0] = inst->x_next;
        inst->res[1] = inst->derived;
        if (PLANT_STEP(inst->arg, inst->res, inst->iw, inst->w, 0) != 0 || !all_finite(inst->x_next, FMU_NX) ||
            !all_finite(inst->derived, FMU_ND)) {
            memcpy(v + FMU_VR_X, x_save, sizeof x_save);
            memcpy(v + FMU_VR_D, d_save, sizeof d_save);
#if FMU_HAS_PERTURB
            memcpy(&inst->d, &d_before, sizeof d_before);
#endif
            return fail(inst, "fmi2DoStep", "plant step at t = %.6g s gave a non-finite state; state not advanced",
                        now + (double)k * FMU_DT);
        }
        for (i = 0; i < FMU_NX; i++) v[FMU_VR_X + i] = inst->x_next[i];
        for (i = 0; i < FMU_ND; i++) v[FMU_VR_D + i] = inst->derived[i];
    }
    inst->d.n_steps += n;
    v[0] = inst->d.t_start + (double)inst->d.n_steps * FMU_DT;
#if FMU_HAS_PERTURB
    pp_measure(v + FMU_VR_PT, (uint64_t)inst->d.n_steps, v + FMU_VR_X, v + FMU_VR_XM);
#endif
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE(c);
    return fail(inst, "fmi2CancelStep", "not supported (canRunAsynchronuously=false)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_INSTANCE(c);
    if (!value) return fail(inst, "fmi2GetStatus", "value is NULL");
    if (s == fmi2DoStepStatus) {
        *value = fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c);
    if (!value) return fail(inst, "fmi2GetRealStatus", "value is NULL");
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->d.v[0];
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_INSTANCE(c);
    (void)inst;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c);
    if (!value) return fail(inst, "fmi2GetBooleanStatus", "value is NULL");
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_INSTANCE(c);
    (void)inst;
    (void)s;
    (void)value;
    return fmi2Discard;
}
