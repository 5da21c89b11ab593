// C++ master: includes the generated header (C++ compatibility) together with the official FMI 2
// headers, loads the library with dlopen/dlsym into the official pointer types, runs two
// instances and moves a serialized state from one to the other.
// Usage: master_dl <librkdms.so> <resource-uri>. Exit code 0 only if all checks passed.
#include "rkdms_fmi2.h"
#include "rkdms_vrs.h"
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <dlfcn.h>
#include <vector>

static int failures = 0;
#define CHECK(cond, what) do { if (!(cond)) { std::printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } } while (0)

static void logger(fmi2ComponentEnvironment, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    va_start(ap, message);
    std::printf("[%s|%d|%s] ", name, int(status), category ? category : "-");
    std::vprintf(message, ap);
    std::printf("\n");
    va_end(ap);
}

template <class T> static T sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { std::printf("FAIL: missing symbol %s\n", name); failures++; }
    return reinterpret_cast<T>(p);
}

int main(int argc, char **argv) {
    if (argc < 3) return 2;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { std::printf("FAIL: dlopen: %s\n", dlerror()); return 1; }
    const char *names[] = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
        "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
        "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
        "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
        "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
        "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
        "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
        "fmi2GetBooleanStatus", "fmi2GetStringStatus"};
    for (const char *n : names) sym<void *>(lib, n);
    auto instantiate = sym<fmi2InstantiateTYPE *>(lib, "fmi2Instantiate");
    auto setup = sym<fmi2SetupExperimentTYPE *>(lib, "fmi2SetupExperiment");
    auto enter = sym<fmi2EnterInitializationModeTYPE *>(lib, "fmi2EnterInitializationMode");
    auto exit_ = sym<fmi2ExitInitializationModeTYPE *>(lib, "fmi2ExitInitializationMode");
    auto doStep = sym<fmi2DoStepTYPE *>(lib, "fmi2DoStep");
    auto getReal = sym<fmi2GetRealTYPE *>(lib, "fmi2GetReal");
    auto setReal = sym<fmi2SetRealTYPE *>(lib, "fmi2SetReal");
    auto getState = sym<fmi2GetFMUstateTYPE *>(lib, "fmi2GetFMUstate");
    auto setState = sym<fmi2SetFMUstateTYPE *>(lib, "fmi2SetFMUstate");
    auto freeState = sym<fmi2FreeFMUstateTYPE *>(lib, "fmi2FreeFMUstate");
    auto size = sym<fmi2SerializedFMUstateSizeTYPE *>(lib, "fmi2SerializedFMUstateSize");
    auto ser = sym<fmi2SerializeFMUstateTYPE *>(lib, "fmi2SerializeFMUstate");
    auto deser = sym<fmi2DeSerializeFMUstateTYPE *>(lib, "fmi2DeSerializeFMUstate");
    auto freeInstance = sym<fmi2FreeInstanceTYPE *>(lib, "fmi2FreeInstance");
    auto terminate = sym<fmi2TerminateTYPE *>(lib, "fmi2Terminate");
    auto setString = sym<fmi2SetStringTYPE *>(lib, "fmi2SetString");
    if (failures) return 1;

    fmi2CallbackFunctions cb = {logger, nullptr, nullptr, nullptr, nullptr};
    fmi2Component a = instantiate("a", fmi2CoSimulation, RKDMS_GUID, argv[2], &cb, fmi2False, fmi2False);
    fmi2Component b = instantiate("b", fmi2CoSimulation, RKDMS_GUID, argv[2], &cb, fmi2False, fmi2False);
    CHECK(a && b, "two instances");
    if (!a || !b) return 1;
    const fmi2ValueReference force[] = {VR_FORCE_D_X, VR_FORCE_D_Z};
    const fmi2ValueReference out[] = {VR_D_X, VR_D_Y, VR_D_Z, VR_V_D_Z, VR_REACTION_A_Z, VR_T_KINETIC, VR_V_GRAVITY};
    const size_t nout = sizeof out / sizeof out[0];
    const fmi2ValueReference scene = VR_SCENE;
    const fmi2String plumbing = "plumbing_pendulum.json";
    for (fmi2Component c : {a, b}) {
        CHECK(setString(c, &scene, 1, &plumbing) == fmi2OK, "plumbing scene");
        CHECK(setup(c, fmi2False, 0, 0.0, fmi2False, 0) == fmi2OK, "setup");
        CHECK(enter(c) == fmi2OK && exit_(c) == fmi2OK, "init");
    }
    const double f[] = {50.0, -20.0};
    CHECK(setReal(a, force, 2, f) == fmi2OK, "input force");
    for (int i = 0; i < 10; i++) CHECK(doStep(a, i * 0.03, 0.03, fmi2True) == fmi2OK, "step a");
    fmi2FMUstate s = nullptr;
    CHECK(getState(a, &s) == fmi2OK, "get state");
    size_t n = 0;
    CHECK(size(a, s, &n) == fmi2OK, "size");
    std::vector<fmi2Byte> blob(n);
    CHECK(ser(a, s, blob.data(), n) == fmi2OK, "serialize");
    fmi2FMUstate sb = nullptr;
    CHECK(deser(b, blob.data(), n, &sb) == fmi2OK, "deserialize into b");
    CHECK(setState(b, sb) == fmi2OK, "set state in b");
    std::vector<double> ya(nout), yb(nout);
    for (int i = 10; i < 20; i++) {
        CHECK(doStep(a, i * 0.03, 0.03, fmi2True) == fmi2OK, "step a");
        CHECK(doStep(b, i * 0.03, 0.03, fmi2True) == fmi2OK, "step b");
    }
    CHECK(getReal(a, out, nout, ya.data()) == fmi2OK && getReal(b, out, nout, yb.data()) == fmi2OK, "outputs");
    CHECK(std::memcmp(ya.data(), yb.data(), nout * sizeof(double)) == 0, "b continues a bit for bit");
    CHECK(freeState(a, &s) == fmi2OK && freeState(b, &sb) == fmi2OK, "free states");
    CHECK(terminate(a) == fmi2OK && terminate(b) == fmi2OK, "terminate");
    freeInstance(a);
    freeInstance(b);
    dlclose(lib);
    std::printf("D after 0.6 s: %.17g %.17g %.17g\n", ya[0], ya[1], ya[2]);
    std::printf("%s: %d failures\n", failures ? "FAILED" : "OK", failures);
    return failures ? 1 : 0;
}
