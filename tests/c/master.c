/* C master linked directly against librkdms.so through include/rkdms_fmi2.h plus the official
 * FMI 2 headers. Usage: master <resource-uri>. The GUID and value references come from
 * rkdms_vrs.h, generated from the Rust variable table by tests/fmi_c.rs.
 * Exit code 0 only if every check passed; each failed check prints a line. */
#include "rkdms_fmi2.h"
#include "rkdms_vrs.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Every export assigned to its official pointer type: a signature drift does not compile. */
static fmi2GetTypesPlatformTYPE *p01 = fmi2GetTypesPlatform;
static fmi2GetVersionTYPE *p02 = fmi2GetVersion;
static fmi2SetDebugLoggingTYPE *p03 = fmi2SetDebugLogging;
static fmi2InstantiateTYPE *p04 = fmi2Instantiate;
static fmi2FreeInstanceTYPE *p05 = fmi2FreeInstance;
static fmi2SetupExperimentTYPE *p06 = fmi2SetupExperiment;
static fmi2EnterInitializationModeTYPE *p07 = fmi2EnterInitializationMode;
static fmi2ExitInitializationModeTYPE *p08 = fmi2ExitInitializationMode;
static fmi2TerminateTYPE *p09 = fmi2Terminate;
static fmi2ResetTYPE *p10 = fmi2Reset;
static fmi2GetRealTYPE *p11 = fmi2GetReal;
static fmi2GetIntegerTYPE *p12 = fmi2GetInteger;
static fmi2GetBooleanTYPE *p13 = fmi2GetBoolean;
static fmi2GetStringTYPE *p14 = fmi2GetString;
static fmi2SetRealTYPE *p15 = fmi2SetReal;
static fmi2SetIntegerTYPE *p16 = fmi2SetInteger;
static fmi2SetBooleanTYPE *p17 = fmi2SetBoolean;
static fmi2SetStringTYPE *p18 = fmi2SetString;
static fmi2GetFMUstateTYPE *p19 = fmi2GetFMUstate;
static fmi2SetFMUstateTYPE *p20 = fmi2SetFMUstate;
static fmi2FreeFMUstateTYPE *p21 = fmi2FreeFMUstate;
static fmi2SerializedFMUstateSizeTYPE *p22 = fmi2SerializedFMUstateSize;
static fmi2SerializeFMUstateTYPE *p23 = fmi2SerializeFMUstate;
static fmi2DeSerializeFMUstateTYPE *p24 = fmi2DeSerializeFMUstate;
static fmi2GetDirectionalDerivativeTYPE *p25 = fmi2GetDirectionalDerivative;
static fmi2SetRealInputDerivativesTYPE *p26 = fmi2SetRealInputDerivatives;
static fmi2GetRealOutputDerivativesTYPE *p27 = fmi2GetRealOutputDerivatives;
static fmi2DoStepTYPE *p28 = fmi2DoStep;
static fmi2CancelStepTYPE *p29 = fmi2CancelStep;
static fmi2GetStatusTYPE *p30 = fmi2GetStatus;
static fmi2GetRealStatusTYPE *p31 = fmi2GetRealStatus;
static fmi2GetIntegerStatusTYPE *p32 = fmi2GetIntegerStatus;
static fmi2GetBooleanStatusTYPE *p33 = fmi2GetBooleanStatus;
static fmi2GetStringStatusTYPE *p34 = fmi2GetStringStatus;

static int failures = 0;
static int errors_logged = 0;
#define CHECK(cond, what) do { if (!(cond)) { printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } } while (0)

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    printf("[%s|%d|%s] ", name, (int)status, category ? category : "-");
    vprintf(message, ap);
    printf("\n");
    va_end(ap);
    if (status >= fmi2Error) errors_logged++;
}

static const fmi2ValueReference OUT[] = {VR_B_X, VR_B_Y, VR_B_Z, VR_D_X, VR_D_Y, VR_D_Z, VR_E_TOTAL, VR_CONSTRAINT_VIOLATION};
#define NOUT (sizeof OUT / sizeof OUT[0])

static int run(fmi2Component c, double t0, int n, double h, double *out) {
    for (int i = 0; i < n; i++) {
        if (fmi2DoStep(c, t0 + i * h, h, fmi2True) != fmi2OK) return 0;
    }
    return fmi2GetReal(c, OUT, NOUT, out) == fmi2OK;
}

int main(int argc, char **argv) {
    if (argc < 2) { fprintf(stderr, "usage: master <resource-uri>\n"); return 2; }
    (void)p01; (void)p02; (void)p03; (void)p04; (void)p05; (void)p06; (void)p07; (void)p08;
    (void)p09; (void)p10; (void)p11; (void)p12; (void)p13; (void)p14; (void)p15; (void)p16;
    (void)p17; (void)p18; (void)p19; (void)p20; (void)p21; (void)p22; (void)p23; (void)p24;
    (void)p25; (void)p26; (void)p27; (void)p28; (void)p29; (void)p30; (void)p31; (void)p32;
    (void)p33; (void)p34;
    CHECK(strcmp(fmi2GetVersion(), "2.0") == 0, "version");
    CHECK(strcmp(fmi2GetTypesPlatform(), "default") == 0, "types platform");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    CHECK(fmi2Instantiate("bad", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", argv[1], &cb, fmi2False, fmi2False) == NULL, "wrong GUID refused");
    CHECK(fmi2Instantiate("me", fmi2ModelExchange, RKDMS_GUID, argv[1], &cb, fmi2False, fmi2False) == NULL, "model exchange refused");
    CHECK(fmi2Instantiate("nocb", fmi2CoSimulation, RKDMS_GUID, argv[1], NULL, fmi2False, fmi2False) == NULL, "NULL callbacks refused");

    fmi2Component c = fmi2Instantiate("c-master", fmi2CoSimulation, RKDMS_GUID, argv[1], &cb, fmi2False, fmi2True);
    CHECK(c != NULL, "instantiate");
    if (!c) return 1;
    fmi2ValueReference scene = VR_SCENE;
    fmi2String plumbing = "plumbing_pendulum.json";
    CHECK(fmi2SetString(c, &scene, 1, &plumbing) == fmi2OK, "select the plumbing scene");
    fmi2String all[] = {"logEvents"};
    CHECK(fmi2SetDebugLogging(c, fmi2False, 1, all) == fmi2OK, "debug logging off");
    fmi2ValueReference pv[] = {VR_MAX_STEP, VR_RHO_INF};
    fmi2Real pval[] = {2e-3, 0.8};
    CHECK(fmi2SetReal(c, pv, 2, pval) == fmi2OK, "set parameters");
    fmi2Real bad = -1.0;
    fmi2ValueReference ev = VR_YOUNG;
    CHECK(fmi2SetReal(c, &ev, 1, &bad) == fmi2Error, "E <= 0 rejected");
    CHECK(fmi2DoStep(c, 0.0, 0.1, fmi2True) == fmi2Error, "DoStep before init rejected");
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 1.0) == fmi2OK, "setup");
    CHECK(fmi2EnterInitializationMode(c) == fmi2OK, "enter init");
    CHECK(fmi2ExitInitializationMode(c) == fmi2OK, "exit init");

    double a[NOUT], b[NOUT];
    CHECK(run(c, 0.0, 5, 0.05, a), "first 0.25 s");
    fmi2FMUstate s = NULL;
    CHECK(fmi2GetFMUstate(c, &s) == fmi2OK && s != NULL, "get state");
    CHECK(run(c, 0.25, 5, 0.05, a), "second 0.25 s");
    CHECK(fmi2SetFMUstate(c, s) == fmi2OK, "set state");
    CHECK(run(c, 0.25, 5, 0.05, b), "replay");
    CHECK(memcmp(a, b, sizeof a) == 0, "replay after SetFMUstate is bit-identical");

    size_t n = 0;
    CHECK(fmi2SerializedFMUstateSize(c, s, &n) == fmi2OK && n > 0, "size");
    fmi2Byte *buf = (fmi2Byte *)malloc(n);
    CHECK(fmi2SerializeFMUstate(c, s, buf, n) == fmi2OK, "serialize");
    CHECK(fmi2SerializeFMUstate(c, s, buf, n - 1) == fmi2Error, "short buffer rejected");
    fmi2FMUstate s2 = NULL;
    CHECK(fmi2DeSerializeFMUstate(c, buf, n - 1, &s2) == fmi2Error && s2 == NULL, "truncated blob rejected");
    buf[n / 2] ^= 1;
    CHECK(fmi2DeSerializeFMUstate(c, buf, n, &s2) == fmi2Error && s2 == NULL, "corrupted blob rejected");
    buf[n / 2] ^= 1;
    CHECK(fmi2DeSerializeFMUstate(c, buf, n, &s2) == fmi2OK && s2 != NULL, "deserialize");
    CHECK(fmi2SetFMUstate(c, s2) == fmi2OK, "set deserialized state");
    CHECK(run(c, 0.25, 5, 0.05, b), "replay from blob");
    CHECK(memcmp(a, b, sizeof a) == 0, "replay after deserialize is bit-identical");
    free(buf);
    CHECK(fmi2FreeFMUstate(c, &s) == fmi2OK && s == NULL, "free state");
    CHECK(fmi2FreeFMUstate(c, &s2) == fmi2OK && s2 == NULL, "free state 2");
    CHECK(fmi2FreeFMUstate(c, &s2) == fmi2OK, "free NULL state is a no-op");

    CHECK(fmi2DoStep(c, 0.5, -0.1, fmi2True) == fmi2Error, "h < 0 rejected");
    CHECK(fmi2DoStep(c, 0.3, 0.1, fmi2True) == fmi2Error, "wrong communication point rejected");
    CHECK(fmi2DoStep(c, 0.5, 0.6, fmi2True) == fmi2Error, "past stop time rejected");
    fmi2ValueReference badvr = 99999;
    fmi2Real v;
    CHECK(fmi2GetReal(c, &badvr, 1, &v) == fmi2Error, "bad value reference rejected");
    CHECK(fmi2GetReal(c, OUT, 1, NULL) == fmi2Error, "NULL value array rejected");
    CHECK(fmi2DoStep(NULL, 0.5, 0.1, fmi2True) == fmi2Error, "NULL component rejected");
    CHECK(fmi2DoStep(c, 0.5, 0.5, fmi2True) == fmi2OK, "step to the stop time");
    fmi2Real tl = -1.0;
    CHECK(fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &tl) == fmi2OK && tl == 1.0, "last successful time");
    fmi2String sv = NULL;
    fmi2ValueReference sc = VR_SCENE;
    CHECK(fmi2GetString(c, &sc, 1, &sv) == fmi2OK && sv && strcmp(sv, "plumbing_pendulum.json") == 0, "scene string");
    CHECK(fmi2Terminate(c) == fmi2OK, "terminate");
    CHECK(fmi2DoStep(c, 1.0, 0.1, fmi2True) == fmi2Error, "DoStep after terminate rejected");
    CHECK(fmi2Reset(c) == fmi2OK, "reset");
    fmi2FreeInstance(c);
    fmi2FreeInstance(NULL);
    CHECK(errors_logged > 0, "errors were logged");
    printf("D after 0.5 s: %.17g %.17g %.17g\n", a[3], a[4], a[5]);
    printf("%s: %d failures\n", failures ? "FAILED" : "OK", failures);
    return failures ? 1 : 0;
}
