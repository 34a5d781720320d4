"""Models as plug-ins (issue 25, item 1): a new harvester model and a new propulsion model,
defined here alone, registered, solved by every joint design, evaluated, bounded and run
through ``casadi-uav solve``; the SCA refuses them by capability. Also the registries' own
checks, the structure key, and the designs' decision keys."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

from casadi_uav import (
    METHODS,
    Scenario,
    bounds,
    evaluate,
    harvesters,
    load_scenario,
    propulsions,
    save_scenario,
    solve_sca,
)
from casadi_uav.cli import main
from casadi_uav.fields import FieldSpec
from casadi_uav.joint import get_solver
from casadi_uav.joint.key import NlpKey
from casadi_uav.model import DESIGNS, FEASIBILITY_TOL, design_of, slot_fractions
from casadi_uav.plugins import LINEAR_HARVEST, QUADRATIC_FLIGHT, NlpParameter
from casadi_uav.scenario import FIELDS, field_table_markdown

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The joint designs' energies equal the evaluator's recomputation of their decision to this
#: relative difference (the Solution's energy is the evaluator's, so they agree exactly).
REL_TOL_SAME = 0.0
#: The CasADi expressions of the new models equal their NumPy forms to this relative
#: difference (round-off of the NLP's units of power).
REL_TOL_EXPRESSIONS = 1e-12


# --------------------------------------------------------------------------- the new models
@dataclass(frozen=True)
class SaturatingHarvester(harvesters.Harvester):
    """Phi(p) = p_top p / (p + p_half): smooth, concave, saturating at p_top."""

    name = "saturating"
    summary = "p_top p / (p + p_half) (a test model)"
    fields = (
        FieldSpec("harvester.p_top", "harvester", "scalar", "W", "p_top",
                  "saturation power (saturating model)", default_text="–", low=1e-9,
                  high=1e3, required=True),
        FieldSpec("harvester.p_half", "harvester", "scalar", "W", "p_half",
                  "half-saturation power (saturating model)", 0.05, low=1e-9, high=1e3),
    )

    p_top: float | None = None
    p_half: float | None = None

    def harvest(self, p_in, eta):
        p_in = np.asarray(p_in, float)
        return self.p_top * p_in / (p_in + self.p_half)

    @classmethod
    def casadi_harvest(cls, r, w, par):
        p_in = r * w  # beam units; the harvest in power units
        return par["sat_top"] * p_in / (p_in + par["sat_half"])

    @classmethod
    def nlp_parameters(cls):
        return (NlpParameter("sat_top", "p_top, power units", lambda h, u: h.p_top / u.power),
                NlpParameter("sat_half", "p_half, beam units",
                             lambda h, u: h.p_half / u.beam))

    def typical_efficiency(self, eta):
        return 0.5 * self.p_top / self.p_half  # the secant at p_half

    def saturation_power(self):
        return self.p_top


@dataclass(frozen=True)
class ConstantPowerPropulsion(propulsions.Propulsion):
    """A flight costs P_fly per second whatever its length, hovering P_hover per second."""

    name = "constant-power"
    summary = "P_fly per second of flight, P_hover per second of hover (a test model)"
    fields = (
        FieldSpec("propulsion.P_fly", "propulsion", "scalar", "W", "P_fly",
                  "power in flight (constant-power model)", 2.0, low=0.0, high=1e6),
        FieldSpec("propulsion.P_hover", "propulsion", "scalar", "W", "P_hover",
                  "power in hover (constant-power model)", 1.0, low=0.0, high=1e6),
    )

    P_fly: float | None = None
    P_hover: float | None = None

    def flight_energy(self, scenario, length, duration):
        return self.P_fly * duration * np.ones_like(np.asarray(length, float))

    def hover_power(self, scenario):
        return self.P_hover

    @classmethod
    def casadi_flight_energy(cls, step2, duration, par):
        return par["const_P_fly"] * duration * step2.numel()

    @classmethod
    def nlp_parameters(cls):
        return (NlpParameter("const_P_fly", "power in flight, W", lambda p, u: p.P_fly),)


NEW_HARVESTER = {"model": "saturating", "p_top": 0.02}
NEW_PROPULSION = {"model": "constant-power", "P_fly": 2.0, "P_hover": 1.0}


@pytest.fixture
def new_models():
    """Register the two models for one test, and remove them after."""
    harvesters.register(SaturatingHarvester)
    propulsions.register(ConstantPowerPropulsion)
    try:
        yield Scenario.generate(0, harvester=NEW_HARVESTER, propulsion=NEW_PROPULSION)
    finally:
        harvesters.unregister("saturating")
        propulsions.unregister("constant-power")


# --------------------------------------------------------------------------- done-when
@pytest.mark.parametrize("method", ["joint", "joint-hd", "joint-hybrid"])
def test_every_joint_design_solves_a_scenario_of_new_models(new_models, method):
    sc = new_models
    sol = METHODS[method].run(sc)
    assert sol.status == "success", sol.solver_status
    rep = evaluate(sc, sol.q, sol.P, sol.X, sol.alpha, sol.fractions)
    assert rep.feasible(FEASIBILITY_TOL)
    assert rep.energy == pytest.approx(sol.energy, rel=REL_TOL_SAME)
    # the propulsion model prices every flight (N + 1 of t = 1 s at 2 W) and the hover (60 s
    # at 1 W); the harvester saturates: no slot harvests more than p_top dt
    assert rep.propulsion_energy == (sc.N + 1) * 2.0 * sc.t_move + 1.0 * sc.T
    assert rep.hover_energy == 1.0 * sc.T
    assert np.all(rep.harvested <= 0.02 * sc.slot_time)


def test_the_nlp_of_new_models_agrees_with_the_evaluator(new_models):
    """The CasADi forms of the new models (harvest, flights, hover) equal their NumPy forms at
    a decision."""
    sc = new_models
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (sc.N, 2))
    P = rng.uniform(0.0, 0.05, (sc.N, sc.K))
    V = rng.normal(size=(sc.N, sc.M, 2)) + 1j * rng.normal(size=(sc.N, sc.M, 2))
    X = 0.1 * V @ np.conj(np.swapaxes(V, 1, 2))
    nlp = get_solver(NlpKey.of(sc))
    expr = nlp.expressions(sc, q, P, X)
    rep = evaluate(sc, q, P, X)
    np.testing.assert_allclose(expr["harvested"], rep.harvested, rtol=REL_TOL_EXPRESSIONS)
    assert expr["propulsion_energy"] == pytest.approx(rep.propulsion_energy,
                                                      rel=REL_TOL_EXPRESSIONS)
    assert expr["energy"] == pytest.approx(rep.energy, rel=REL_TOL_EXPRESSIONS)


def test_the_bounds_of_new_models(new_models):
    sc = new_models
    assert not bounds.certified_infeasible(sc)
    bits = bounds.certified_bits_upper(sc)
    assert np.all(np.isfinite(bits)) and np.all(bits >= sc.R)
    # the harvester saturates: without a power limit each slot still harvests at most p_top
    # dt, so a finite demand is proved infeasible...
    unlimited = bounds.certified_bits_upper(sc, unlimited_power=True)
    assert np.all(np.isfinite(unlimited)) and np.all(unlimited >= bits)
    assert bounds.certified_infeasible(sc.replace(R=2.0 * unlimited))
    # ...and the energy balance (linear harvesters only) does not apply
    assert bounds.certified_energy_balance(sc) == (0.0, math.inf)


def test_casadi_uav_solve_runs_a_scenario_file_of_new_models(new_models, tmp_path, capsys):
    path = tmp_path / "new_models.json"
    save_scenario(new_models, path)
    stored = json.loads(path.read_text())
    assert stored["harvester"] == {"model": "saturating", "p_top": 0.02, "p_half": 0.05}
    assert stored["propulsion"] == NEW_PROPULSION
    assert load_scenario(path).equals(new_models)
    out = tmp_path / "joint.json"
    assert main(["solve", "--method", "joint", "--scenario-file", str(path), "--out",
                 str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["status"] == "success"
    assert result["scenario"]["harvester"]["model"] == "saturating"
    capsys.readouterr()


@pytest.mark.parametrize("method", ["sca-paper", "sca-conservative"])
def test_the_sca_refuses_new_models_by_capability(new_models, method, tmp_path, capsys):
    sc = new_models
    with pytest.raises(ValueError, match="'saturating'"):
        METHODS[method].run(sc)
    with pytest.raises(ValueError, match="linear in the received power"):
        solve_sca(sc)
    path = tmp_path / "new_models.json"
    save_scenario(sc, path)
    out = tmp_path / "sca.json"
    code = main(["solve", "--method", method, "--scenario-file", str(path), "--out",
                 str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "saturating" in err and LINEAR_HARVEST in err
    assert not out.exists()
    # by capability, not by name: the new propulsion with the paper's harvester is refused
    # for its flight energy, and a new model with the capability passes
    with pytest.raises(ValueError, match=f"propulsion model with '{QUADRATIC_FLIGHT}'.*"
                                         "'constant-power'"):
        METHODS[method].run(sc.replace(harvester=None))

    @dataclass(frozen=True)
    class Rectenna(harvesters.LinearHarvester):
        name = "rectenna"  # eta p_in under another name: it has the capability

    harvesters.register(Rectenna)
    try:
        assert METHODS[method].takes(Scenario.generate(0, harvester={"model": "rectenna"}))
        assert not METHODS[method].takes(sc)
    finally:
        harvesters.unregister("rectenna")


def test_the_field_table_holds_the_rows_of_registered_models(new_models):
    names = [s.name for s in FIELDS]
    assert {"harvester.p_top", "harvester.p_half", "propulsion.P_fly",
            "propulsion.P_hover"} <= set(names)
    assert names.index("harvester.p_sat") < names.index("harvester.p_top") < names.index(
        "propulsion")
    assert "saturating" in FIELDS.spec("harvester.model").choices
    assert '"constant-power"' in FIELDS.spec("propulsion.model").range_text


def test_after_unregistering_the_docs_tables_are_the_committed_ones(new_models):
    with_new = field_table_markdown("parameters")
    assert "p_top" in with_new
    harvesters.unregister("saturating")
    propulsions.unregister("constant-power")
    try:
        for kind, path in (("ranges", "README.md"), ("parameters", "docs/formulation.md")):
            text = open(os.path.join(ROOT, path), encoding="utf-8").read()
            assert field_table_markdown(kind) in text
        with pytest.raises(ValueError, match="'harvester.model'.*must be one of"):
            Scenario.generate(0, harvester={"model": "saturating"})
        with pytest.raises(ValueError, match=r"'harvester'.*unknown key\(s\) \['p_top'\]"):
            Scenario.generate(0, harvester=NEW_HARVESTER)
    finally:
        harvesters.register(SaturatingHarvester)
        propulsions.register(ConstantPowerPropulsion)


# --------------------------------------------------------------------------- the registries
def test_registering_refuses_incomplete_or_clashing_models():
    @dataclass(frozen=True)
    class NoForm(harvesters.Harvester):
        name = "no-form"

        def harvest(self, p_in, eta):
            return eta * np.asarray(p_in)

    with pytest.raises(ValueError, match="implement casadi_harvest, typical_efficiency"):
        harvesters.register(NoForm)

    @dataclass(frozen=True)
    class Clash(SaturatingHarvester):
        name = "clash"
        fields = (dataclasses.replace(SaturatingHarvester.fields[0], name="harvester.p_sat",
                                      high=1.0),
                  SaturatingHarvester.fields[1])
        p_top: float | None = None

    with pytest.raises(ValueError, match="dataclass fields must be the keys"):
        harvesters.register(Clash)
    with pytest.raises(ValueError, match="registered already"):
        harvesters.register(harvesters.LogisticHarvester)
    with pytest.raises(ValueError, match="subclasses casadi_uav.propulsions.Propulsion"):
        propulsions.register(SaturatingHarvester)
    with pytest.raises(ValueError, match="default harvester model 'linear' cannot be removed"):
        harvesters.unregister("linear")

    @dataclass(frozen=True)
    class Unknown(ConstantPowerPropulsion):
        name = "unknown-capability"
        capabilities = frozenset({"teleports"})

    with pytest.raises(ValueError, match="unknown capabilities"):
        propulsions.register(Unknown)
    assert "saturating" not in harvesters.HARVESTER_MODELS


def test_a_model_validates_and_codes_its_own_fields(new_models):
    model = harvesters.Harvester.from_value({"model": "saturating", "p_top": 1})
    assert model.to_dict() == {"model": "saturating", "p_top": 1.0, "p_half": 0.05}
    assert isinstance(model.p_top, float)
    for value, match in [
        ({"model": "saturating"}, r"'harvester.p_top'.*required by the saturating model"),
        ({"model": "saturating", "p_top": -1.0}, r"'harvester.p_top'.*> 0"),
        ({"model": "saturating", "p_top": 1.0, "a": 1.0},
         r"'harvester.a'.*not a parameter of the saturating model.*p_top, p_half"),
        ({"model": "linear", "p_top": 1.0}, r"'harvester.p_top'.*not a parameter.*uses eta"),
    ]:
        with pytest.raises(ValueError, match=match):
            harvesters.Harvester.from_value(value)


# --------------------------------------------------------------------------- the structure key
def test_the_structure_key_carries_every_part(new_models):
    sc = new_models
    key = NlpKey.of(sc, "half-duplex", fixed_trajectory=True)
    assert key.harvester is SaturatingHarvester and key.propulsion is ConstantPowerPropulsion
    assert key.design is DESIGNS["half-duplex"] and (key.K, key.M, key.N) == sc.shape
    assert get_solver(key) is get_solver(NlpKey.of(sc, DESIGNS["half-duplex"],
                                                   fixed_trajectory=True))
    paper = Scenario.generate(0)
    with pytest.raises(ValueError, match="harvester is 'linear' but this solver was built "
                                         "for 'saturating'"):
        get_solver(key).parameters(paper, np.zeros((sc.N, 2)))
    with pytest.raises(ValueError, match="shared = 9 must be at most N = 8"):
        NlpKey.of(sc, samples=2, shared=9)
    assert NlpKey.of(sc, shared=3).shared == 0  # one sample shares nothing
    with pytest.raises(ValueError, match="unknown design"):
        NlpKey.of(sc, "simplex")


def test_a_receding_horizon_flies_a_rotary_wing_scenario(tmp_path, capsys):
    """Issue 25: 'casadi-uav fly --policy hedged-hd' on a rotary-wing scenario failed with
    'this solver was built for quadratic' (the re-planner never passed the propulsion on)."""
    path = tmp_path / "rotary.json"
    save_scenario(Scenario.generate(0, N=3, propulsion={"model": "rotary-wing"}), path)
    out = tmp_path / "flight"
    code = main(["fly", "--policy", "hedged-hd", "--scenario-file", str(path), "--out",
                 str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    flight = json.loads((out / "flight.json").read_text())
    assert flight["scenario"]["propulsion"]["model"] == "rotary-wing"


# --------------------------------------------------------------------------- designs
@pytest.mark.parametrize("name", list(DESIGNS))
def test_a_design_maps_its_decision_to_fractions_and_back(name):
    design = DESIGNS[name]
    rng = np.random.default_rng(0)
    N = 5
    value = {None: None, "alpha": rng.uniform(0, 1, N),
             "fractions": rng.dirichlet(np.ones(3), N)}[design.key]
    F = design.slot_fractions(N, value)
    assert F.shape == (N, 3)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    back = design.decision_value(F)
    assert (back is None) if value is None else np.array_equal(back, value)
    kwargs = design.decision_kwargs(F)
    assert design_of(**kwargs) is design
    np.testing.assert_array_equal(slot_fractions(N, **kwargs), F)
    assert design.value_shape(N) == (None if value is None else value.shape)
    np.testing.assert_array_equal(design.charge(F), F[:, 0] + F[:, 1])
    np.testing.assert_array_equal(design.upload(F), F[:, 1] + F[:, 2])
    for part, column in zip(("wpt", "simultaneous", "upload"), F.T, strict=True):
        if not design.uses(part):
            assert np.all(column == 0.0)
    # the CasADi form of one slot's fractions, with a symbolic decision value
    sym = ca.SX.sym("v", design.value_rows or 1, 1)
    parts = design.part_fractions(sym if design.key else None)
    assert len(parts) == 3
