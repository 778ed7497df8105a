"""Properties over random circuits and parameters (hypothesis; bounded and derandomized for CI).

* Random valid circuits of the library's blocks run, and a batch equals the same systems run one
  by one (to 1e-12: batched and single kernels may round differently).
* Random invalid wirings raise ``WiringError`` and nothing else.
* Random parameter values either run, with every recorded value finite, or raise ``ValueError``,
  and which of the two is decided by the value alone: NaN and infinities everywhere, zero and
  negatives where the block needs a positive value. (Values of a larger magnitude can make a
  fixed-step integration unstable; the simulator then stops with ``SimulationError`` naming the
  state key, see ``test_core.py::test_nonfinite_state_stops_the_run_and_keeps_the_records``.)
"""

from __future__ import annotations

import math

import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neurobody import Circuit, Simulator, WiringError
from neurobody.blocks import (
    CPG,
    SAM,
    AlphaMotorNeuron,
    BifurcationController,
    LowPass,
    MuscleAfferents,
    PhaseMonitor,
    ReflexPlasticity,
)

BOUNDED = settings(
    max_examples=15, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
BATCH = 3

#: kind -> (constructor of n units and one per-batch parameter, that parameter's range)
MENU = {
    "lowpass": (lambda n, p: LowPass(n, tau=p), (0.5, 5.0)),
    "cpg": (lambda n, p: CPG(n, tau=p), (0.5, 2.0)),
    "afferents": (lambda n, p: MuscleAfferents(n, scale_length=p), (0.5, 2.0)),
    "sam": (lambda n, p: SAM(n, tau_h=p), (5.0, 50.0)),
    "motor": (lambda n, p: AlphaMotorNeuron(n, g=p), (0.0, 0.5)),
    "controller": (lambda n, p: BifurcationController(tau_mu=p), (1.0, 10.0)),
    "phase": (lambda n, p: PhaseMonitor(n, offset=p), (-3.0, 3.0)),
    "plasticity": (lambda n, p: ReflexPlasticity(n, tau_h=p), (5.0, 50.0)),
}


_STATELESS = {"afferents", "motor"}


@st.composite
def plans(draw) -> dict:
    """A valid circuit as data: blocks with per-batch parameters, and each input wired to an
    output of the same shape, set to a constant, or disconnected. A feedthrough output feeds only
    later blocks, so there is no algebraic loop."""
    n = draw(st.sampled_from([2, 3]))
    # at least one block with a state (a circuit without is refused: it has nothing to integrate)
    kinds = draw(st.lists(st.sampled_from(sorted(MENU)), min_size=1, max_size=4).filter(lambda k: set(k) - _STATELESS))
    params = [draw(st.lists(st.floats(*MENU[k][1]), min_size=BATCH, max_size=BATCH)) for k in kinds]
    probes = [MENU[k][0](n, 1.0) for k in kinds]
    wires, constants, disconnected = [], {}, []
    for i, block in enumerate(probes):
        for port in block.input_ports:
            sources = [
                f"b{j}.{out.name}"
                for j, other in enumerate(probes)
                for out in other.output_ports
                if out.shape == port.shape and (not out.feedthrough or j < i)
            ]
            pick = draw(st.integers(0, len(sources) + 1))
            if pick < len(sources):
                wires.append(f"{sources[pick]} -> b{i}.{port.name}")
            elif pick == len(sources):
                constants[f"b{i}.{port.name}"] = draw(st.floats(-1.0, 1.0))
            else:
                disconnected.append(f"b{i}.{port.name}")
    return {"n": n, "kinds": kinds, "params": params, "wires": wires, "constants": constants, "off": disconnected}


def build(plan: dict, element: int | None = None) -> Circuit:
    """The planned circuit for the whole batch, or for batch element ``element`` alone."""
    blocks = {}
    for i, (kind, values) in enumerate(zip(plan["kinds"], plan["params"], strict=True)):
        p = torch.tensor(values, dtype=torch.float64) if element is None else values[element]
        blocks[f"b{i}"] = MENU[kind][0](plan["n"], p)
    return Circuit(blocks, wires=plan["wires"], constants=plan["constants"], disconnected=plan["off"])


def outputs_of(circuit: Circuit) -> list[str]:
    return [f"{b}.{p.name}" for b, block in circuit.blocks.items() for p in block.output_ports]


def run(circuit: Circuit, batch: int):
    sim = Simulator(circuit, dt=0.01, record=outputs_of(circuit), every=5, chunk=5, progress=False)
    return sim.run(circuit.initial_state(batch), 0.2)


@BOUNDED
@given(plans())
def test_random_valid_circuits_run_and_a_batch_equals_its_systems_one_by_one(plan):
    batched = run(build(plan), BATCH)
    for key in batched.records.keys(True, True):
        assert bool(torch.isfinite(batched.records[key]).all()), key
    for b in range(BATCH):
        single = run(build(plan, b), 1)
        for key in single.records.keys(True, True):
            torch.testing.assert_close(single.records[key][0], batched.records[key][b], rtol=1e-12, atol=1e-12)
        for name, ev in single.events.items():
            mine = batched.events[name].of(b)
            torch.testing.assert_close(ev.time, mine.time, rtol=1e-12, atol=1e-12)
            torch.testing.assert_close(ev.values, mine.values, rtol=1e-12, atol=1e-12)


#: ways to break a valid plan; each returns the broken (wires, constants, disconnected)
def _unknown_block(w, c, d, i):
    return [f"ghost.{w[i].split('.', 1)[1]}" if k == i else x for k, x in enumerate(w)], c, d


def _unknown_port(w, c, d, i):
    src, dst = w[i].split(" -> ")
    return [f"{src.split('.')[0]}.nope -> {dst}" if k == i else x for k, x in enumerate(w)], c, d


def _wired_twice(w, c, d, i):
    return w, {**c, w[i].split(" -> ")[1]: 0.0}, d


def _unconnected(w, c, d, i):
    return w[:i] + w[i + 1 :], c, d


def _malformed(w, c, d, i):
    return [x.replace("->", "=>") if k == i else x for k, x in enumerate(w)], c, d


def _without_port(w, c, d, i):
    return [x.split(".")[0] + " -> " + x.split(" -> ")[1] if k == i else x for k, x in enumerate(w)], c, d


BREAKS = [_unknown_block, _unknown_port, _wired_twice, _unconnected, _malformed, _without_port]


@BOUNDED
@given(plans().filter(lambda p: p["wires"]), st.sampled_from(BREAKS), st.data())
def test_random_invalid_wirings_raise_wiring_error_and_nothing_else(plan, breaks, data):
    i = data.draw(st.integers(0, len(plan["wires"]) - 1))
    wires, constants, off = breaks(plan["wires"], plan["constants"], plan["off"], i)
    blocks = {f"b{k}": MENU[kind][0](plan["n"], 1.0) for k, kind in enumerate(plan["kinds"])}
    try:
        Circuit(blocks, wires=wires, constants=constants, disconnected=off)
    except WiringError:
        return
    raise AssertionError(f"{breaks.__name__} of {plan['wires'][i]!r} was accepted")


@BOUNDED
@given(st.sampled_from([2, 3]), st.data())
def test_random_shape_mismatches_and_loops_raise_wiring_error(n, data):
    """A wire between ports of different shapes, or a loop of feedthrough outputs."""
    blocks = {"aff": MuscleAfferents(n), "sam": SAM(n), "motor": AlphaMotorNeuron(n)}
    inputs = {"aff.length": 0.0, "aff.velocity": 0.0, "sam.ia": 0.0, "sam.ii": 0.0, "sam.ib": 0.0}
    inputs |= {"motor.drive": 0.0, "motor.afferents": 0.0, "motor.weights": 0.0}
    if data.draw(st.booleans()):
        wire, dst = "aff.afferents -> sam.ia", "sam.ia"  # (2n,) into (n,)
        wires = [wire]
    else:
        wires = ["aff.ia -> sam.ia", "sam.I -> aff.length"]
        dst = None
        for w in wires:
            inputs.pop(w.split(" -> ")[1])
    if dst:
        inputs.pop(dst)
    try:
        Circuit(blocks, wires=wires, constants=inputs)
    except WiringError as err:
        assert "does not match" in str(err) or "algebraic loop" in str(err)
        return
    raise AssertionError(f"{wires} was accepted")


#: kind -> (a circuit around the block, given one parameter's name and value; parameters that must be > 0)
PARAMETERS = {
    "lowpass": (lambda **p: Circuit({"b": LowPass(2, **p)}, constants={"b.u": 0.5}), {"tau": True}),
    "cpg": (
        lambda **p: Circuit({"b": CPG(2, **p)}, constants={"b.I": 0.1, "b.z": 0.73}),
        {"tau": True, "c": True, "a": False, "delta": False, "eps_coupling": False, "initial_phase": False},
    ),
    "sam": (
        lambda **p: Circuit({"b": SAM(2, **p)}, constants={"b.ia": 0.1, "b.ii": 0.2, "b.ib": 0.3}),
        {"tau_h": True, "p_bvp": True, "ib_sign": False, "spindle_weight": False},
    ),
    "afferents": (
        lambda **p: Circuit(
            {"b": MuscleAfferents(2, **p), "f": LowPass(4, tau=1.0)},
            wires=["b.afferents -> f.u"],
            constants={"b.length": 1.2, "b.velocity": -0.3},
        ),
        {"scale_length": True, "reference_length": False},
    ),
    "controller": (
        lambda **p: Circuit({"b": BifurcationController(**p)}, constants={"b.E": 0.05}),
        {"tau_mu": True, "tau_e": True, "eps_stable": True, "steepness": True, "initial_ed": True, "z_span": False},
    ),
}

_BAD = st.sampled_from([math.nan, math.inf, -math.inf])
_VALUES = st.one_of(_BAD, st.just(0.0), st.floats(-100.0, -1e-3), st.floats(1e-2, 100.0))


@settings(BOUNDED, max_examples=60)
@given(st.sampled_from(sorted(PARAMETERS)), st.data())
def test_random_parameter_values_run_or_raise_value_error(kind, data):
    make, names = PARAMETERS[kind]
    name = data.draw(st.sampled_from(sorted(names)))
    per_batch = data.draw(st.booleans())
    values = data.draw(st.lists(_VALUES, min_size=2, max_size=2)) if per_batch else [data.draw(_VALUES)]
    value = torch.tensor(values, dtype=torch.float64) if per_batch else values[0]
    bad = any(not math.isfinite(v) or (names[name] and v <= 0) for v in values)
    try:
        circuit = make(**{name: value})
        result = run(circuit, 2)
    except ValueError as err:
        # a value can be refused for more than its sign: the CPG's has to oscillate
        assert bad or "no oscillation" in str(err), f"{kind}({name}={values}) raised {err}"
        assert f"{name}=" in str(err) or f"{name}'" in str(err) or f"{name} " in str(err), str(err)
        return
    assert not bad, f"{kind}({name}={values}) was accepted"
    for key in result.records.keys(True, True):
        assert bool(torch.isfinite(result.records[key]).all()), f"{kind}({name}={values}): {key} is not finite"
