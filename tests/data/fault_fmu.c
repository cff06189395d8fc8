/* A tiny FMI 2.0 Co-Simulation FMU that misbehaves on purpose, for the reliability tests.
 *
 * Variables (value references): 0 y = t (output, the FMU's time), 1 u (input, echoed in
 * nothing), 2 fault_time (parameter, s), 3 fault_kind (parameter): 0 none, 1 fmi2Error,
 * 2 fmi2Fatal, 3 fmi2Discard from the doStep that starts at t >= fault_time, 4 y = NaN and
 * 5 y = +Inf from t >= fault_time, 6 a segmentation fault and 7 abort() in that doStep.
 */
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    double t, u, fault_time, fault_kind;
    fmi2CallbackFunctions cb;
    char name[64];
} Fault;

static int at_fault(const Fault* f, double t) { return t >= f->fault_time - 1e-12; }

static void say(Fault* f, fmi2Status s, const char* msg) {
    if (f->cb.logger) f->cb.logger(f->cb.componentEnvironment, f->name, s, "logStatusError", "%s", msg);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    Fault* f;
    (void)guid; (void)res; (void)vis; (void)log;
    if (type != fmi2CoSimulation || !cb) return NULL;
    f = (Fault*)calloc(1, sizeof(Fault));
    if (!f) return NULL;
    f->cb = *cb;
    f->fault_time = 1e300;
    strncpy(f->name, name ? name : "fault", sizeof f->name - 1);
    return f;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop; ((Fault*)c)->t = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { ((Fault*)c)->t = 0; return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Fault* f = (Fault*)c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
            case 0:
                v[i] = f->t;
                if (at_fault(f, f->t) && f->fault_kind == 4) v[i] = NAN;
                if (at_fault(f, f->t) && f->fault_kind == 5) v[i] = INFINITY;
                break;
            case 1: v[i] = f->u; break;
            case 2: v[i] = f->fault_time; break;
            case 3: v[i] = f->fault_kind; break;
            default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Fault* f = (Fault*)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 1) f->u = v[i];
        else if (vr[i] == 2) f->fault_time = v[i];
        else if (vr[i] == 3) f->fault_kind = v[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set) {
    Fault* f = (Fault*)c;
    (void)no_set;
    if (at_fault(f, t)) {
        int kind = (int)f->fault_kind;
        if (kind == 1) { say(f, fmi2Error, "fault: doStep returns fmi2Error"); return fmi2Error; }
        if (kind == 2) { say(f, fmi2Fatal, "fault: doStep returns fmi2Fatal"); return fmi2Fatal; }
        if (kind == 3) { say(f, fmi2Discard, "fault: doStep returns fmi2Discard"); return fmi2Discard; }
        if (kind == 6) { volatile int* p = NULL; *p = 1; }
        if (kind == 7) abort();
    }
    f->t = t + h;
    return fmi2OK;
}

/* the rest of the FMI 2.0 Co-Simulation API: nothing to do */
#define NO_TYPE(fn, T) fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
NO_TYPE(fmi2GetInteger, fmi2Integer)
NO_TYPE(fmi2GetBoolean, fmi2Boolean)
NO_TYPE(fmi2GetString, fmi2String)
NO_TYPE(fmi2SetInteger, const fmi2Integer)
NO_TYPE(fmi2SetBoolean, const fmi2Boolean)
NO_TYPE(fmi2SetString, const fmi2String)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v) {
    (void)k; *v = ((Fault*)c)->t; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
