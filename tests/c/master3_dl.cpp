// FMI 3.0 C++ master: includes the generated header (C++ compatibility) together with the
// official FMI 3 headers, loads the library with dlopen/dlsym into the official pointer types
// (every function of fmi3Functions.h must be there), runs two instances and moves a serialized
// state from one to the other. Usage: master3_dl <librkdms.so> <resource-path>.
// Exit code 0 only if all checks passed.
#include "rkdms_fmi3.h"
#include "rkdms_vrs3.h"
#include <cstdio>
#include <cstring>
#include <dlfcn.h>
#include <vector>

static int failures = 0;
#define CHECK(cond, what) do { if (!(cond)) { std::printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } } while (0)

static void logger(fmi3InstanceEnvironment, fmi3Status status, fmi3String category, fmi3String message) {
    std::printf("[%d|%s] %s\n", int(status), category ? category : "-", message);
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
    for (const char *n : RKDMS_FMI3_FUNCTIONS) sym<void *>(lib, n);
    auto instantiate = sym<fmi3InstantiateCoSimulationTYPE *>(lib, "fmi3InstantiateCoSimulation");
    auto enter = sym<fmi3EnterInitializationModeTYPE *>(lib, "fmi3EnterInitializationMode");
    auto exit_ = sym<fmi3ExitInitializationModeTYPE *>(lib, "fmi3ExitInitializationMode");
    auto doStep = sym<fmi3DoStepTYPE *>(lib, "fmi3DoStep");
    auto getF64 = sym<fmi3GetFloat64TYPE *>(lib, "fmi3GetFloat64");
    auto setString = sym<fmi3SetStringTYPE *>(lib, "fmi3SetString");
    auto getState = sym<fmi3GetFMUStateTYPE *>(lib, "fmi3GetFMUState");
    auto freeState = sym<fmi3FreeFMUStateTYPE *>(lib, "fmi3FreeFMUState");
    auto setState = sym<fmi3SetFMUStateTYPE *>(lib, "fmi3SetFMUState");
    auto size = sym<fmi3SerializedFMUStateSizeTYPE *>(lib, "fmi3SerializedFMUStateSize");
    auto ser = sym<fmi3SerializeFMUStateTYPE *>(lib, "fmi3SerializeFMUState");
    auto deser = sym<fmi3DeserializeFMUStateTYPE *>(lib, "fmi3DeserializeFMUState");
    auto terminate = sym<fmi3TerminateTYPE *>(lib, "fmi3Terminate");
    auto freeInstance = sym<fmi3FreeInstanceTYPE *>(lib, "fmi3FreeInstance");
    if (failures) return 1;

    fmi3ValueReference scene = VR_SCENE;
    fmi3String plumbing = "plumbing_pendulum.json";
    fmi3Instance c[2];
    for (int k = 0; k < 2; k++) {
        c[k] = instantiate(k ? "b" : "a", RKDMS_TOKEN, argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                           nullptr, 0, nullptr, logger, nullptr);
        CHECK(c[k] != nullptr, "instantiate");
        if (!c[k]) return 1;
        CHECK(setString(c[k], &scene, 1, &plumbing, 1) == fmi3OK, "scene");
        CHECK(enter(c[k], fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK, "enter init");
        CHECK(exit_(c[k]) == fmi3OK, "exit init");
    }
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    for (int i = 0; i < 4; i++) CHECK(doStep(c[0], i * 0.05, 0.05, fmi3True, &ev, &term, &early, &last) == fmi3OK, "step a");
    fmi3FMUState s = nullptr;
    CHECK(getState(c[0], &s) == fmi3OK, "get state");
    size_t n = 0;
    CHECK(size(c[0], s, &n) == fmi3OK, "size");
    std::vector<fmi3Byte> buf(n);
    CHECK(ser(c[0], s, buf.data(), n) == fmi3OK, "serialize");
    CHECK(freeState(c[0], &s) == fmi3OK, "free");
    fmi3FMUState s2 = nullptr;
    CHECK(deser(c[1], buf.data(), n, &s2) == fmi3OK, "deserialize in b");
    CHECK(setState(c[1], s2) == fmi3OK, "set in b");
    CHECK(freeState(c[1], &s2) == fmi3OK, "free in b");
    fmi3ValueReference pd = VR_POS_D;
    double ya[3], yb[3];
    for (int k = 0; k < 2; k++) {
        for (int i = 4; i < 8; i++) CHECK(doStep(c[k], i * 0.05, 0.05, fmi3True, &ev, &term, &early, &last) == fmi3OK, "step");
        CHECK(getF64(c[k], &pd, 1, k ? yb : ya, 3) == fmi3OK, "get pos_D");
    }
    CHECK(std::memcmp(ya, yb, sizeof ya) == 0, "b continues a bit for bit");
    for (int k = 0; k < 2; k++) {
        CHECK(terminate(c[k]) == fmi3OK, "terminate");
        freeInstance(c[k]);
    }
    dlclose(lib);
    std::printf("%s: %d failures\n", failures ? "FAILED" : "OK", failures);
    return failures ? 1 : 0;
}
