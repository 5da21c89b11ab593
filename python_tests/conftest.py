"""Shared fixtures: the FMU under test (RKDMS_FMU or target/fmu/rkdms.fmu, built by
`rkdms fmu`) and its variable table read from modelDescription.xml. With
RKDMS_REQUIRE_FMI_TOOLS=1 (set by scripts/test.sh) a skipped test fails: a master that cannot
be imported must not pass silently."""
import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def fmu_path():
    # Absolute, so that no library changing the working directory can make it dangle.
    p = pathlib.Path(os.environ.get("RKDMS_FMU", ROOT / "target" / "fmu" / "rkdms.fmu")).resolve()
    assert p.exists(), f"{p} missing: build it with `cargo build --release && target/release/rkdms fmu`"
    return str(p)


@pytest.fixture(scope="session")
def md(fmu_path):
    from fmpy import read_model_description
    return read_model_description(fmu_path)


@pytest.fixture(scope="session")
def vrs(md):
    return {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture(scope="session")
def unzipped(fmu_path, tmp_path_factory):
    from fmpy import extract
    return extract(fmu_path, unzipdir=str(tmp_path_factory.mktemp("fmu")))


def _skips_fail():
    return os.environ.get("RKDMS_REQUIRE_FMI_TOOLS") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    rep = (yield).get_result()
    if rep.skipped and _skips_fail() and not hasattr(rep, "wasxfail"):
        rep.outcome = "failed"
        rep.longrepr = f"skipped, but RKDMS_REQUIRE_FMI_TOOLS=1 forbids skips: {rep.longrepr}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    rep = (yield).get_result()
    if rep.skipped and _skips_fail():
        rep.outcome = "failed"
        rep.longrepr = f"skipped, but RKDMS_REQUIRE_FMI_TOOLS=1 forbids skips: {rep.longrepr}"


_KEEP = []


@pytest.fixture(autouse=True)
def _restore_fmpy_logger_proxy():
    """fmpy 0.3.32 keeps one process-global Python logger behind its native variadic proxy
    (fmpy/logging): after a simulate_fmu(logger=...) that callback is freed, and the next FMU
    logging through fmpy's default callbacks would jump into freed memory. Re-point the proxy
    at a long-lived default logger after every test."""
    yield
    from ctypes import byref
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(printLogMessage)
    _KEEP.append(cb)
    addLoggerProxy(byref(cb))
