#!/usr/bin/env python3
"""A third-party FMI importer (FMPy) against the GTM FMU, for tests/fmu.rs.

  fmu_check.py validate FMU OUT.json
  fmu_check.py doublet FMU REFERENCE_LOG.csv OUT.json
  fmu_check.py record FMU OUT.csv
  fmu_check.py strips FMU N STRIP_THEORY REFERENCE_LOG.csv OUT.json

FMU is an FMI 2.0 or 3.0 co-simulation FMU (the version is read from its description).

`doublet` drives the FMU through FMPy's FMU2Slave with the elevator doublet of the
reference scenario (0.5 deg, from 1 s, 0.5 s up and 0.5 s down; the inputs are increments on
trim, held over each communication step) at variable communication steps, and compares every
output at every communication point with the row of the reference log at that time. It also
runs two instances side by side, resets one and flies it again, and makes the calls the FMU
must refuse. The figures go to OUT.json.

`strips` flies the same doublet (single instance, variable steps) with the parameters n = N
and strip_theory = STRIP_THEORY, compares it with the reference log of the same scenario, and
with a second instance at the default quasi-steady strips (which must differ); it also sets an
unknown strip theory, which initialization must refuse.

`record` flies one instance through the same doublet at fixed 20 ms communication steps for
2 s and writes every output at every communication point, each value in Python's shortest
round-trip form (so equal files mean bit-identical outputs), for the golden-output test
(tests/golden.rs).
"""
import json
import sys

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
from fmpy.fmi3 import FMU3Slave
from fmpy import calloc, free
from fmpy.validation import validate_fmu

AMPLITUDE = 0.008726646
START, DURATION = 1.0, 1.0
H = 0.001
STOP_MS = 3000
PATTERN_MS = [1, 2, 3, 5, 4]
EDGES_MS = [1000, 1500, 2000]


def doublet(t):
    """The scenario's doublet, with the same floating-point operations as plant::sim::inputs."""
    s = t - START
    if s < 0.0 or not s < DURATION:
        return 0.0
    return AMPLITUDE if s < 0.5 * DURATION else -AMPLITUDE


class Slave:
    """One instance, with the calls of either FMI version under one name."""

    def __init__(self, fmu, name, messages):
        self.v3 = fmu.v3
        kwargs = dict(guid=fmu.md.guid, unzipDirectory=fmu.dir,
                      modelIdentifier=fmu.md.coSimulation.modelIdentifier, instanceName=name)
        if self.v3:
            self.s = FMU3Slave(**kwargs)
            self.s.instantiate(logMessage=lambda env, status, category, message:
                               messages.append(message.decode(errors="replace")))
        else:
            self.s = FMU2Slave(**kwargs)

            def logger(env, instance, status, category, message):
                messages.append(message.decode(errors="replace"))

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._keep = (logger, callbacks)
            self.s.instantiate(callbacks=callbacks)

    def setup(self):
        if not self.v3:
            self.s.setupExperiment(startTime=0.0)

    def enter(self):
        if self.v3:
            self.s.enterInitializationMode(startTime=0.0)
        else:
            self.s.enterInitializationMode()

    def initialize(self):
        self.setup()
        self.enter()
        self.s.exitInitializationMode()

    def get_real(self, vrs):
        return self.s.getFloat64(vrs) if self.v3 else self.s.getReal(vrs)

    def set_real(self, vrs, values):
        return self.s.setFloat64(vrs, values) if self.v3 else self.s.setReal(vrs, values)

    def set_integer(self, vrs, values):
        return self.s.setInt32(vrs, values) if self.v3 else self.s.setInteger(vrs, values)

    def __getattr__(self, name):
        return getattr(self.s, name)


class Fmu:
    def __init__(self, path):
        self.md = read_model_description(path)
        self.v3 = self.md.fmiVersion.startswith("3")
        self.dir = extract(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.out_vr = [self.vr[n] for n in self.outputs]

    def instance(self, name, messages):
        return Slave(self, name, messages)

    def initialize(self, slave):
        slave.initialize()


def steps():
    """(t_ms, h_ms): variable steps of the pattern, cut at the doublet's edges."""
    t, k = 0, 0
    while t < STOP_MS:
        h = min(PATTERN_MS[k % len(PATTERN_MS)], STOP_MS - t)
        for edge in EDGES_MS:
            if t < edge < t + h:
                h = edge - t
        yield t, h
        t += h
        k += 1


def fly(fmu, slave, elevator=True, until_ms=STOP_MS, each=None):
    """Drives one instance; returns {t_ms: outputs}."""
    rows = {}
    for t_ms, h_ms in steps():
        if t_ms >= until_ms:
            break
        t = t_ms * H
        slave.set_real([fmu.vr["delta_elevator_rad"]], [doublet(t) if elevator else 0.0])
        rows[t_ms] = slave.get_real(fmu.out_vr)
        if each:
            each(t_ms)
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=h_ms * H)
    return rows


def compare(fmu, rows, log):
    """Largest difference of each output from the log, relative to the output's peak."""
    columns = log.dtype.names
    worst, worst_name, compared = 0.0, None, 0
    for k, name in enumerate(fmu.outputs):
        if name not in columns:
            continue
        compared += 1
        ref = log[name]
        scale = max(np.max(np.abs(ref)), 1e-300)
        for t_ms, values in rows.items():
            d = abs(values[k] - ref[t_ms]) / scale
            if not d <= worst:
                worst, worst_name = d, name
    return worst, worst_name, compared


def expect_error(call, messages, needle):
    before = len(messages)
    try:
        call()
    except FMICallException:
        logged = messages[before:]
        return {"refused": True, "logged": any(needle in m for m in logged), "messages": logged}
    return {"refused": False, "logged": False, "messages": messages[before:]}


def doublet_mode(path, reference, out):
    fmu = Fmu(path)
    log = np.genfromtxt(reference, delimiter=",", names=True)
    assert np.allclose(log["time_s"][:STOP_MS], np.arange(STOP_MS) * H), "the reference log is not at 1 kHz"
    result = {"outputs": len(fmu.outputs), "fmi_version": fmu.md.fmiVersion}
    messages = []
    # One instance, variable steps.
    a = fmu.instance("a", messages)
    fmu.initialize(a)
    rows = fly(fmu, a)
    result["single"], result["single_worst_output"], result["compared_outputs"] = compare(fmu, rows, log)
    result["communication_points"] = len(rows)
    # Reset, and the same flight's first second again.
    a.reset()
    fmu.initialize(a)
    again = fly(fmu, a, until_ms=1200)
    result["after_reset"] = compare(fmu, again, log)[0]
    a.terminate()
    a.freeInstance()
    # Two instances side by side: b with the doublet, c at trim, stepped in turn.
    b, c = fmu.instance("b", messages), fmu.instance("c", messages)
    fmu.initialize(b)
    fmu.initialize(c)
    theta = fmu.outputs.index("theta_rad")
    c_theta = []

    def step_c(t_ms):
        c.set_real([fmu.vr["delta_elevator_rad"]], [0.0])
        c_theta.append(c.get_real(fmu.out_vr)[theta])
        c.doStep(currentCommunicationPoint=t_ms * H, communicationStepSize=step_of[t_ms] * H)

    step_of = dict(steps())
    rows_b = fly(fmu, b, each=step_c)
    result["side_by_side"] = compare(fmu, rows_b, log)[0]
    result["trim_instance_theta_drift"] = float(max(abs(x - c_theta[0]) for x in c_theta))
    result["trim_theta"] = c.get_real([fmu.vr["trim_theta_rad"]])[0]
    for s in (b, c):
        s.terminate()
        s.freeInstance()
    # Calls the FMU must refuse, each with a message through the logger.
    errors = {}
    d = fmu.instance("d", messages)
    errors["step_before_initialization"] = expect_error(
        lambda: d.doStep(currentCommunicationPoint=0.0, communicationStepSize=H), messages, "DoStep")
    d.reset()
    d.set_integer([fmu.vr["n"]], [0])
    d.setup()
    d.enter()
    errors["bad_n"] = expect_error(d.exitInitializationMode, messages, "n")
    d.reset()
    errors["set_output"] = expect_error(lambda: d.set_real([fmu.vr["theta_rad"]], [1.0]), messages, "theta_rad")
    d.reset()
    d.setString([fmu.vr["data_file"]], ["/no/such/data.json"])
    d.setup()
    d.enter()
    errors["missing_data_file"] = expect_error(d.exitInitializationMode, messages, "/no/such/data.json")
    d.reset()
    fmu.initialize(d)
    errors["fractional_step"] = expect_error(
        lambda: d.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0015), messages, "macro steps")
    d.reset()
    fmu.initialize(d)
    errors["parameter_after_initialization"] = expect_error(
        lambda: d.set_real([fmu.vr["trim_mach"]], [0.7]), messages, "cannot be set")
    d.reset()
    fmu.initialize(d)
    errors["nan_input"] = expect_error(
        lambda: d.set_real([fmu.vr["delta_elevator_rad"]], [float("nan")]), messages, "finite")
    d.freeInstance()
    result["errors"] = errors
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


def strips_mode(path, n, theory, reference, out):
    fmu = Fmu(path)
    log = np.genfromtxt(reference, delimiter=",", names=True)
    messages = []
    flights = {}
    for name in (theory, "quasi_steady"):
        s = fmu.instance(name, messages)
        s.set_integer([fmu.vr["n"]], [n])
        if name == theory:
            s.setString([fmu.vr["strip_theory"]], [theory])
        fmu.initialize(s)
        got = s.getString([fmu.vr["strip_theory"]])[0]
        flights[name] = (fly(fmu, s), got.decode() if isinstance(got, bytes) else got)
        s.terminate()
        s.freeInstance()
    rows, got = flights[theory]
    result = {"fmi_version": fmu.md.fmiVersion, "strip_theory": got}
    result["against_reference"], result["worst_output"], result["compared_outputs"] = compare(fmu, rows, log)
    result["quasi_steady_against_reference"] = compare(fmu, flights["quasi_steady"][0], log)[0]
    bad = fmu.instance("bad", messages)
    bad.setString([fmu.vr["strip_theory"]], ["theodorsen"])
    bad.setup()
    bad.enter()
    result["unknown_theory"] = expect_error(bad.exitInitializationMode, messages, "strip_theory")
    bad.freeInstance()
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


def record_mode(path, out):
    fmu = Fmu(path)
    slave = fmu.instance("record", [])
    fmu.initialize(slave)
    with open(out, "w") as f:
        f.write(",".join(["time_ms"] + fmu.outputs) + "\n")
        for t_ms in range(0, 2000 + 1, 20):
            t = t_ms * H
            slave.set_real([fmu.vr["delta_elevator_rad"]], [doublet(t)])
            f.write(",".join([str(t_ms)] + [repr(float(v)) for v in slave.get_real(fmu.out_vr)]) + "\n")
            if t_ms < 2000:
                slave.doStep(currentCommunicationPoint=t, communicationStepSize=20 * H)
    slave.terminate()
    slave.freeInstance()


def main():
    mode = sys.argv[1]
    if mode == "validate":
        problems = validate_fmu(sys.argv[2])
        # FMPy's own driver, at its defaults but the step.
        r = simulate_fmu(sys.argv[2], stop_time=0.5, step_size=H, output=["theta_rad", "load_factor"])
        with open(sys.argv[3], "w") as f:
            json.dump({"problems": problems, "rows": len(r), "finite": bool(np.all(np.isfinite(r["theta_rad"]))),
                       "theta_start": float(r["theta_rad"][0]), "theta_end": float(r["theta_rad"][-1])}, f)
    elif mode == "doublet":
        doublet_mode(sys.argv[2], sys.argv[3], sys.argv[4])
    elif mode == "strips":
        strips_mode(sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6])
    elif mode == "record":
        record_mode(sys.argv[2], sys.argv[3])
    else:
        raise SystemExit(f"unknown mode {mode}")


if __name__ == "__main__":
    main()
