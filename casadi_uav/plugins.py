"""Models as plug-ins: the base of the harvester and propulsion models, and their registries.

A model of a kind (``"harvester"``: the received RF power -> the harvested power of a device;
``"propulsion"``: the energy of the UAV's flights and hovering) is one class, registered in
the :class:`Registry` of its kind (:data:`casadi_uav.harvesters.HARVESTER_MODELS`,
:data:`casadi_uav.propulsions.PROPULSION_MODELS`; ``register`` in each module). The class
holds everything that depends on the model:

* its fields: the rows of the field table (``<kind>.<key>``, real scalars with their ranges
  and defaults; :data:`casadi_uav.scenario.FIELDS` shows the rows of every registered model),
  and the scenario fields it reads (``uses``, e.g. ``eta``);
* validation and the JSON codec (:meth:`Registry.from_value`, :meth:`PluginModel.to_dict`);
* its NumPy form (read by the evaluator, :mod:`casadi_uav.model`), its CasADi form with its
  NLP parameters and scales (read by the joint NLP), its start hints and its terms of the
  certified bounds (:mod:`casadi_uav.bounds`): the methods of the kind's base class;
* its capabilities: what methods may rely on (:data:`CAPABILITIES`; the SCA takes only the
  models that have the capabilities it needs, :class:`casadi_uav.methods.Method`).

An instance is one model with its parameters (a frozen dataclass; ``Scenario.harvester``,
``Scenario.propulsion``). A new model is a subclass of the kind's base class, registered with
its module's ``register``; nothing else in the package names a model.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from .fields import FieldSpec, check_real, fail

__all__ = ["PluginModel", "Registry", "NlpParameter", "CAPABILITIES", "LINEAR_HARVEST",
           "QUADRATIC_FLIGHT"]

#: The harvest is eta p_in, linear in the received power with the scenario's efficiency eta:
#: the SCA's surrogates (linear in the harvest) and the half-duplex product form need it.
LINEAR_HARVEST = "linear harvest"
#: The flight energy is tau ||q[n+1] - q[n]||^2 / t^2, convex quadratic in the hover points:
#: the SCA's trajectory SOCP (24) needs it.
QUADRATIC_FLIGHT = "quadratic flight energy"
#: Every capability a model may declare, with what it promises.
CAPABILITIES = {
    LINEAR_HARVEST: "Phi(p_in) = eta p_in (the paper's (11))",
    QUADRATIC_FLIGHT: "E_p = tau ||q[n+1] - q[n]||^2 / t^2 (the paper's (12))",
}


@dataclass(frozen=True)
class NlpParameter:
    """One global scalar the model adds to the joint NLP's parameter vector.

    Attributes
    ----------
    name : str
        Symbol name (unique in the NLP, e.g. ``"harvest_a"``).
    unit : str
        Unit and meaning, for humans (in the NLP's units, docs/formulation.md, section 2.6).
    value : callable
        ``value(model, scales) -> float`` from the scenario's model instance and the NLP's
        units ``scales`` (``scales.power``, ``scales.beam``: W per unit).
    """

    name: str
    unit: str
    value: Callable[[Any, Any], float]


class PluginModel:
    """Base of every model class (module docstring).

    A model class is a frozen dataclass whose fields are exactly the keys of its rows
    ``fields`` (each None by default: a missing optional parameter takes its row's default, a
    missing required one is an error naming it).

    Class attributes
    ----------------
    group : str
        The kind: ``"harvester"`` or ``"propulsion"`` (set by the kind's base class).
    name : str
        Its name: the ``"model"`` value of a scenario file.
    summary : str
        One line for the field table (e.g. ``"(12) with τ"``).
    fields : tuple of FieldSpec
        Its parameters, rows ``"<group>.<key>"`` of kind ``"scalar"``.
    uses : tuple of str
        Scenario fields it reads (e.g. ``("eta",)``).
    capabilities : frozenset of str
        What methods may rely on (:data:`CAPABILITIES`).
    """

    group: ClassVar[str] = ""
    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    fields: ClassVar[tuple[FieldSpec, ...]] = ()
    uses: ClassVar[tuple[str, ...]] = ()
    capabilities: ClassVar[frozenset[str]] = frozenset()

    def __post_init__(self) -> None:
        for spec in self.fields:
            value = getattr(self, spec.key)
            if value is None:
                if spec.required:
                    fail(spec.name, value, f"is required by the {self.name} model")
                value = spec.default
            object.__setattr__(self, spec.key, check_real(spec, value))

    @property
    def model(self) -> str:
        """Its name (:attr:`name`), the ``"model"`` of its JSON object."""
        return self.name

    def parameters(self) -> dict[str, float]:
        """Its parameters by key (every row of :attr:`fields`)."""
        return {s.key: getattr(self, s.key) for s in self.fields}

    def to_dict(self) -> dict[str, Any]:
        """Its JSON object: ``{"model": name, <every parameter>}``."""
        return {"model": self.name, **self.parameters()}

    @classmethod
    def parameter_note(cls) -> str:
        """What the model reads, for the error on a key that is not its parameter."""
        if cls.uses:
            return f"it uses {', '.join(cls.uses)}"
        if cls.fields:
            return f"its parameters are {', '.join(s.key for s in cls.fields)}"
        return "it has no parameters"


class Registry(Mapping):
    """The registered model classes of one kind, by name (a read-only mapping; module
    docstring).

    Parameters
    ----------
    group : str
        The kind (``"harvester"``, ``"propulsion"``).
    base : type
        The kind's base class (every model subclasses it).
    symbol, role : str
        The paper's symbol and the role of the scenario field holding the model (its row of
        the field table).
    """

    def __init__(self, group: str, base: type, symbol: str, role: str) -> None:
        self.group, self.base, self.symbol, self.role = group, base, symbol, role
        self._classes: dict[str, type] = {}

    # ------------------------------------------------------------- the mapping
    def __getitem__(self, name: str) -> type:
        return self._classes[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)

    def __repr__(self) -> str:
        return f"Registry({self.group!r}, {list(self._classes)})"

    @property
    def default(self) -> str:
        """The model of a scenario that names none: the first registered (the paper's)."""
        return next(iter(self._classes))

    # ------------------------------------------------------------- registering
    def register(self, cls: type, *, replace: bool = False) -> type:
        """Register a model class (usable as a class decorator); returns it.

        Raises
        ------
        ValueError
            When the class is not a complete model of this kind (a subclass of the kind's
            base, a frozen dataclass whose fields are its rows, every abstract method
            implemented), its name is taken (unless ``replace``), or a row has the name of
            another model's row with another meaning.
        """
        what = f"{self.group} model {getattr(cls, 'name', cls)!r}"
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise ValueError(f"{what}: a {self.group} model subclasses "
                             f"{self.base.__module__}.{self.base.__name__}")
        if not isinstance(cls.name, str) or not cls.name or cls.name == "model":
            raise ValueError(f"{what}: needs a name (a non-empty string)")
        if cls.name in self._classes and not replace:
            raise ValueError(f"{what} is registered already (replace=True replaces it)")
        if inspect.isabstract(cls):
            missing = sorted(getattr(cls, "__abstractmethods__", ()))
            raise ValueError(f"{what}: implement {', '.join(missing)}")
        if not dataclasses.is_dataclass(cls):
            raise ValueError(f"{what}: must be a frozen dataclass")
        keys = {s.key for s in cls.fields}
        if {f.name for f in dataclasses.fields(cls)} != keys:
            raise ValueError(f"{what}: its dataclass fields must be the keys of its rows "
                             f"{sorted(keys)}")
        unknown = sorted(set(cls.capabilities) - set(CAPABILITIES))
        if unknown:
            raise ValueError(f"{what}: unknown capabilities {unknown}; known: "
                             f"{sorted(CAPABILITIES)}")
        for spec in cls.fields:
            if spec.group != self.group or spec.name != f"{self.group}.{spec.key}" or (
                    spec.kind != "scalar") or spec.key == "model":
                raise ValueError(f"{what}: row {spec.name!r} must be a scalar row named "
                                 f"'{self.group}.<key>' of group {self.group!r}")
            for other_name, other in self._classes.items():
                if other_name == cls.name:
                    continue
                clash = [o for o in other.fields if o.key == spec.key and o != spec]
                if clash:
                    raise ValueError(f"{what}: row {spec.name!r} has another meaning in the "
                                     f"{other_name} model; use another key")
        self._classes[cls.name] = cls
        return cls

    def unregister(self, name: str) -> type:
        """Remove a registered model (not the default one); returns its class."""
        if name not in self._classes:
            raise KeyError(f"no {self.group} model {name!r}")
        if name == self.default:
            raise ValueError(f"the default {self.group} model {name!r} cannot be removed")
        return self._classes.pop(name)

    # ------------------------------------------------------------- models
    def model_class(self, value: Any) -> type:
        """The model class of a name, a class or an instance.

        Raises
        ------
        ValueError
            An unknown name, or not a model of this kind.
        """
        if isinstance(value, str):
            if value not in self._classes:
                raise ValueError(f"unknown {self.group} model {value!r}; use one of "
                                 f"{list(self._classes)}")
            return self._classes[value]
        if isinstance(value, self.base):
            return type(value)
        if isinstance(value, type) and issubclass(value, self.base):
            return value
        raise ValueError(f"{value!r} is not a {self.group} model")

    def from_value(self, value: Any) -> Any:
        """A model instance from an instance, a dict ``{"model": ..., <parameters>}`` or None
        (the default model).

        Raises
        ------
        ValueError
            Naming the unknown key or the invalid field (``<group>.<name>``).
        """
        group = self.group
        if value is None:
            return self._classes[self.default]()
        if isinstance(value, self.base):
            return value
        if not isinstance(value, dict):
            fail(group, value, f"must be an object like {{'model': '{self.default}'}}")
        known = {"model"} | {s.key for cls in self._classes.values() for s in cls.fields}
        unknown = sorted(str(k) for k in value if k not in known)
        if unknown:
            fail(group, value, f"has unknown key(s) {unknown}")
        if "model" not in value:
            fail(group, value, "needs a 'model'")
        name = value["model"]
        if not isinstance(name, str) or name not in self._classes:
            fail(f"{group}.model", name, f"must be one of {list(self._classes)}")
        cls = self._classes[name]
        own = {s.key for s in cls.fields}
        for key in value:
            if key != "model" and key not in own:
                fail(f"{group}.{key}", value[key], f"is not a parameter of the {name} model "
                     f"({cls.parameter_note()})")
        return cls(**{k: v for k, v in value.items() if k != "model"})

    # ------------------------------------------------------------- the field table
    def rows(self) -> tuple[FieldSpec, ...]:
        """The rows of the kind in the field table: the scenario field holding the model,
        its ``model`` choice and every registered model's parameters (in registration
        order)."""
        default = self.default
        out = [
            FieldSpec(self.group, "scenario", "object", "", self.symbol, self.role,
                      {"model": default},
                      default_text=f'{{"model": "{default}"}} (also when absent)'),
            FieldSpec(f"{self.group}.model", self.group, "choice", "", "–",
                      "; ".join(f"{n}: {c.summary}" for n, c in self._classes.items()),
                      default, default_text=f'"{default}"', choices=tuple(self._classes),
                      required=True)]
        seen = set()
        for cls in self._classes.values():
            for spec in cls.fields:
                if spec.name not in seen:
                    seen.add(spec.name)
                    out.append(spec)
        return tuple(out)
