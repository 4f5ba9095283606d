"""Model files: the TOML modelling language, capsules, and JSON export.

A model file is data.  It is read with :mod:`tomllib`, every key is checked against what
the language allows, and every expression goes through the whitelisting parser of
:mod:`bg_core.expressions`; nothing in it is evaluated.

The language (the product's user-facing model-file contract: small, readable, stable;
extended, never changed)::

    bonds = ["U -> j_a", "j_a -> R_a", "b7: K.2 -> j_m", "motor.shaft -> gear.input"]
    [model]       name, description, extends (a derived capsule's base)
    [parameters]  Ra = 1.52  or  Ra = { value, unit, component, tolerance, description }
                  or a derived one: Ls = { expr = "Lls + Lm", unit = "H" }
    [inputs]      U = "24*(t > 0)"  or  U = { expr = "...", unit = "V" }
    [elements]    R_a = { type = "R", r = "Ra" }, ...
    [sensors]     i_a = { type = "Df", at = "j_a", unit = "A" }
    [outputs]     (as sensors; simulation outputs that diagnosis does not use)
    [ports]       shaft = "j_m"            (capsules: outside name -> inner element)
    [submodels.motor]  capsule = "dc_motor", parameters = { Ra = 2.0 }, inputs = {...}
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import sympy

from bg_core.elements import (
    ELEMENT_SPECS,
    LAW_SYMBOLS,
    Element,
    Input,
    Law,
    Sensor,
    make_element,
    state_name,
)
from bg_core.exceptions import BondError, BondGraphError, ModelFileError
from bg_core.expressions import RESERVED_NAMES, constant_value, parse_expression
from bg_core.graph import BondGraph
from bg_core.limits import (
    MAX_MODEL_FILE_BYTES,
    check_toml_data,
    check_toml_text,
    read_text_file,
)
from bg_core.model_json import equations_to_json, model_to_dict
from bg_core.resources import CAPSULE_DIR, DATA_DIR, MODEL_DIR, resolve_inside
from bg_core.types import ElementKind, Parameter, Port

__all__ = [
    "DATA_DIR",
    "CAPSULE_DIR",
    "MODEL_DIR",
    "load_model",
    "loads_model",
    "model_to_dict",
    "equations_to_json",
]


_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_END = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")
_TOP_KEYS = {"bonds", "model", "parameters", "inputs", "elements", "sensors", "outputs",
             "ports", "submodels"}
_MODEL_KEYS = {"name", "description", "extends", "notes", "source"}
_PARAM_KEYS = {"value", "unit", "component", "tolerance", "description", "expr"}
_SENSOR_KEYS = {"type", "at", "unit", "description"}
_SUB_KEYS = {"capsule", "parameters", "inputs", "description"}
_RESERVED = {"t", "pi"}
_SIGNAL_KINDS = {"parameter", "input", "sensor", "output"}
_POSITIVE_KEYS = {("I", "i"), ("C", "c")}
_MAX_DEPTH = 16


def _fail(where: str, msg: str) -> ModelFileError:
    return ModelFileError(f"{where}: {msg}")


@dataclass
class _Flat:
    """Everything collected while flattening capsules, before expressions are parsed."""

    elements: dict[str, tuple[str, dict[str, Any], str]] = field(default_factory=dict)
    bonds: list[tuple[str | None, Port, Port, str]] = field(default_factory=list)
    params: dict[str, tuple[dict[str, Any], str]] = field(default_factory=dict)
    inputs: dict[str, tuple[dict[str, Any], str, str]] = field(default_factory=dict)
    sensors: dict[str, tuple[dict[str, Any], str, bool, str]] = field(default_factory=dict)


def _read_toml(path: Path, where: str) -> dict[str, Any]:
    # A regular file of bounded size only: refused before it is opened otherwise.
    text = read_text_file(path, where)
    return _parse_toml(text, str(path))


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    check_toml_text(text, where)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise _fail(where, f"malformed TOML: {err}") from None
    except (RecursionError, MemoryError, ValueError) as err:
        raise _fail(where, f"malformed TOML: {' '.join(str(err).split())[:200]}") from None
    check_toml_data(data, where)
    return data


def _find_capsule(ref: str, base_dir: Path, library: Sequence[Path], roots: Sequence[Path],
                  where: str) -> Path:
    """The capsule file a reference names, confined to ``roots`` (symlinks followed)."""
    if not isinstance(ref, str) or not ref:
        raise _fail(where, f"'capsule' must be a capsule name or a path, found {ref!r}")
    shown = repr(ref if len(ref) <= 60 else f"{ref[:57]}...")
    if "\0" in ref:
        raise _fail(where, f"capsule {shown}: expected a name or a path, found a NUL character")
    explicit = ref.endswith(".toml") or "/" in ref or os.sep in ref
    cand = []
    if explicit:
        cand.append((base_dir / ref) if not Path(ref).is_absolute() else Path(ref))
    else:
        cand.append(base_dir / f"{ref}.toml")
        cand.extend(Path(d) / f"{ref}.toml" for d in library)
    try:
        for c in cand:
            real = resolve_inside(c, roots)
            if real is None and (explicit or c.is_symlink() or c.exists()):
                allowed = " or ".join(dict.fromkeys(str(Path(r).resolve()) for r in roots))
                raise _fail(where, f"capsule {shown} resolves to {str(c.resolve())!r}, outside the "
                                   f"folders capsules may come from (the capsule library and the "
                                   f"model's own folder, with their subfolders: {allowed})")
            if real is not None and real.is_file():
                return real
    except (OSError, RuntimeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        size = f" ({len(ref)} characters)" if len(ref) > 60 else ""
        raise _fail(where, f"capsule {shown}{size} cannot be looked up: {reason}") from None
    looked = ", ".join(str(c.parent) for c in cand)
    raise _fail(where, f"capsule {ref!r} not found (looked in {looked})")


def _merge(base: dict[str, Any], derived: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, val in derived.items():
        if key == "bonds":
            out["bonds"] = list(base.get("bonds", [])) + list(val)
        elif key == "model":
            m = dict(base.get("model", {}))
            m.update({k: v for k, v in val.items() if k != "extends"})
            out["model"] = m
        elif isinstance(val, dict) and isinstance(base.get(key), dict):
            merged = dict(base[key])
            merged.update(val)
            out[key] = merged
        else:
            out[key] = val
    return out


def _resolve_extends(data: dict[str, Any], path: Path, library: Sequence[Path],
                     roots: Sequence[Path], where: str, depth: int) -> dict[str, Any]:
    model = data.get("model", {})
    if not isinstance(model, dict) or "extends" not in model:
        return data
    if depth > _MAX_DEPTH:
        raise _fail(where, f"'extends' nests more than {_MAX_DEPTH} levels (a cycle?)")
    base_path = _find_capsule(model["extends"], path.parent, library, roots,
                              f"{where}: [model] extends")
    base = _read_toml(base_path, str(base_path))
    base = _resolve_extends(base, base_path, library, roots, str(base_path), depth + 1)
    return _merge(base, data)


class _Loader:
    def __init__(self, library: Sequence[Path], roots: Sequence[Path] = ()) -> None:
        self.library = list(library)
        # Capsule files may come from these folders (and their subfolders) only.
        self.roots = [*roots, *self.library]
        self.flat = _Flat()
        self.model_name = "model"
        self.description = ""

    # -- phase 1: flatten ---------------------------------------------------------
    def collect(self, data: dict[str, Any], path: Path | None, where: str, prefix: str,
                overrides: Mapping[str, Any], input_overrides: Mapping[str, Any],
                parent_scope: str, depth: int) -> dict[str, Port]:
        if depth > _MAX_DEPTH:
            raise _fail(where, f"capsules nest more than {_MAX_DEPTH} levels (a cycle?)")
        base_dir = path.parent if path is not None else Path.cwd()
        if path is not None:
            data = _resolve_extends(data, path, self.library, self.roots, where, 0)
        unknown = sorted(set(data) - _TOP_KEYS)
        if unknown:
            raise _fail(where, f"unknown top-level key {unknown[0]!r} "
                               f"(expected {', '.join(sorted(_TOP_KEYS))})")
        model = self._table(data, "model", where)
        bad = sorted(set(model) - _MODEL_KEYS)
        if bad:
            raise _fail(where, f"[model]: unknown key {bad[0]!r} "
                               f"(expected {', '.join(sorted(_MODEL_KEYS))})")
        if depth == 0:
            self.model_name = str(model.get("name", path.stem if path else "model"))
            self.description = str(model.get("description", ""))
        p = prefix

        for name, spec in self._table(data, "parameters", where).items():
            self._check_name(name, where, "parameter")
            w = f"{where}: parameter {name!r}"
            if isinstance(spec, bool) or not isinstance(spec, int | float | dict):
                raise _fail(w, f"expected a number or a table, found {spec!r}")
            spec = {"value": spec} if not isinstance(spec, dict) else dict(spec)
            bad = sorted(set(spec) - _PARAM_KEYS)
            if bad:
                raise _fail(w, f"unknown key {bad[0]!r} "
                               f"(expected {', '.join(sorted(_PARAM_KEYS))})")
            if name in overrides:
                ov = overrides[name]
                if isinstance(ov, dict):
                    spec.update(ov)
                elif isinstance(ov, str):
                    spec.pop("value", None)
                    spec["expr"] = ov
                    spec["_scope"] = parent_scope
                else:
                    spec["value"] = ov
                    spec.pop("expr", None)
            self.flat.params[p + name] = (spec, w)
        for name in overrides:
            if name not in self._table(data, "parameters", where):
                has = ", ".join(self._table(data, "parameters", where)) or "none"
                raise _fail(where, f"override of unknown parameter {name!r} "
                                   f"(the capsule has: {has})")

        for name, spec in self._table(data, "inputs", where).items():
            self._check_name(name, where, "input")
            w = f"{where}: input {name!r}"
            scope = p
            if name in input_overrides:
                spec, scope = input_overrides[name], parent_scope
            if isinstance(spec, str | int | float) and not isinstance(spec, bool):
                spec = {"expr": spec}
            if not isinstance(spec, dict) or "expr" not in spec:
                raise _fail(w, "expected an expression string or a table with 'expr', "
                               f"found {spec!r}")
            bad = sorted(set(spec) - {"expr", "unit", "description", "known"})
            if bad:
                raise _fail(w, f"unknown key {bad[0]!r} (expected expr, unit, description, "
                               "known)")
            if not isinstance(spec.get("known", True), bool):
                raise _fail(w, f"key 'known': expected true or false, found "
                               f"{spec['known']!r}")
            if (p + name) in self.flat.params:
                raise _fail(w, "a parameter has the same name")
            self.flat.inputs[p + name] = (spec, w, scope)
        for name in input_overrides:
            if name not in self._table(data, "inputs", where):
                raise _fail(where, f"override of unknown input {name!r}")

        for name, spec in self._table(data, "elements", where).items():
            self._check_name(name, where, "element")
            w = f"{where}: element {name!r}"
            if not isinstance(spec, dict):
                raise _fail(w, "expected a table such as { type = \"R\", r = \"R1\" }, "
                               f"found {spec!r}")
            if "type" not in spec:
                raise _fail(w, "missing key 'type'")
            if (p + name) in self.flat.elements:
                raise _fail(w, "duplicate element name")
            self.flat.elements[p + name] = (p, spec, w)

        # Submodels first (their ports are needed by the bonds).
        sub_ports: dict[str, dict[str, Port]] = {}
        for inst, spec in self._table(data, "submodels", where).items():
            self._check_name(inst, where, "submodel")
            w = f"{where}: submodel {inst!r}"
            if not isinstance(spec, dict) or "capsule" not in spec:
                raise _fail(w, "expected a table with key 'capsule'")
            if (p + inst) in self.flat.elements:
                raise _fail(w, "an element has the same name")
            for key in ("parameters", "inputs"):
                if not isinstance(spec.get(key, {}), dict):
                    raise _fail(w, f"key {key!r}: expected a table such as {{ Ra = 2.0 }}, "
                                   f"found {type(spec[key]).__name__} {spec[key]!r}")
            params = dict(spec.get("parameters", {}))
            for k, v in spec.items():
                if k not in _SUB_KEYS:
                    params[k] = v
            cpath = _find_capsule(spec["capsule"], base_dir, self.library, self.roots, w)
            cdata = _read_toml(cpath, str(cpath))
            sub_ports[inst] = self.collect(
                cdata, cpath, str(cpath), f"{p}{inst}.", params, dict(spec.get("inputs", {})),
                p, depth + 1,
            )

        for i, text in enumerate(self._list(data, "bonds", where)):
            w = f"{where}: bond {i + 1} ({text!r})"
            if not isinstance(text, str):
                raise _fail(w, "expected a string such as \"A -> B\"")
            bond_name, tail, head = self._parse_bond(text, w)
            t = self._resolve_end(tail, p, sub_ports, w)
            h = self._resolve_end(head, p, sub_ports, w)
            self.flat.bonds.append(((p + bond_name) if bond_name else None, t, h, w))

        for table, diag in (("sensors", True), ("outputs", False)):
            for name, spec in self._table(data, table, where).items():
                self._check_name(name, where, table[:-1])
                w = f"{where}: {table[:-1]} {name!r}"
                if not isinstance(spec, dict):
                    raise _fail(w, "expected a table such as { type = \"De\", at = \"j1\" }")
                bad = sorted(set(spec) - _SENSOR_KEYS)
                if bad:
                    raise _fail(w, f"unknown key {bad[0]!r} "
                                   f"(expected {', '.join(sorted(_SENSOR_KEYS))})")
                if spec.get("type") not in ("De", "Df"):
                    raise _fail(w, f"'type' must be \"De\" or \"Df\", found {spec.get('type')!r}")
                if not isinstance(spec.get("at"), str):
                    raise _fail(w, "missing key 'at' (the junction or element measured)")
                at = self._resolve_end(spec["at"], p, sub_ports, w).element
                self.flat.sensors[p + name] = ({**spec, "at": at}, w, diag, p)

        ports: dict[str, Port] = {}
        for name, inner in self._table(data, "ports", where).items():
            w = f"{where}: port {name!r}"
            if not isinstance(inner, str):
                raise _fail(w, f"expected the name of an inner element, found {inner!r}")
            ports[name] = self._resolve_end(inner, p, sub_ports, w)
        return ports

    def _table(self, data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
        val = data.get(key, {})
        if not isinstance(val, dict):
            raise _fail(where, f"[{key}] must be a table, found {type(val).__name__}")
        return val

    def _list(self, data: dict[str, Any], key: str, where: str) -> list[Any]:
        val = data.get(key, [])
        if not isinstance(val, list):
            raise _fail(where, f"'{key}' must be a list of strings such as \"A -> B\"")
        return val

    def _check_name(self, name: str, where: str, what: str) -> None:
        if not _NAME.match(name):
            raise _fail(where, f"{what} name {name!r} is not a valid identifier "
                               "(letters, digits and _, not starting with a digit)")
        if name in _RESERVED or (what in _SIGNAL_KINDS and name in RESERVED_NAMES):
            raise _fail(where, f"{what} name {name!r} is reserved (a function, constant or "
                               "keyword of the expression language)")

    def _parse_bond(self, text: str, where: str) -> tuple[str | None, str, str]:
        name = None
        body = text
        if ":" in text:
            name, _, body = text.partition(":")
            name = name.strip()
            if not _NAME.match(name):
                raise _fail(where, f"bond name {name!r} is not a valid identifier")
        parts = [s.strip() for s in body.split("->")]
        if len(parts) != 2 or not all(parts):
            raise _fail(where, "expected \"A -> B\" (power flows from A to B)")
        for s in parts:
            if not _END.match(s):
                raise _fail(where, f"{s!r} is not an element name or element.port")
        return name, parts[0], parts[1]

    def _resolve_end(self, ref: str, prefix: str, sub_ports: Mapping[str, Mapping[str, Port]],
                     where: str) -> Port:
        if not _END.match(ref):
            raise _fail(where, f"{ref!r} is not an element name or element.port")
        head, _, rest = ref.partition(".")
        if head in sub_ports:
            if not rest:
                raise BondError(f"{where}: {ref!r} is a submodel; name one of its ports "
                                f"({', '.join(f'{head}.{k}' for k in sub_ports[head]) or 'none'})")
            if rest not in sub_ports[head]:
                raise BondError(f"{where}: submodel {head!r} has no port {rest!r} "
                                f"(ports: {', '.join(sub_ports[head]) or 'none'})")
            return sub_ports[head][rest]
        full = prefix + head
        if full not in self.flat.elements:
            raise BondError(f"{where}: unknown element {head!r}")
        return Port(full, rest or None)

    # -- phase 2: build -----------------------------------------------------------
    def build(self) -> BondGraph:
        bg = BondGraph(self.model_name, self.description)
        flat = self.flat
        base_syms: dict[str, sympy.Expr] = {"t": sympy.Symbol("t")}
        derived: dict[str, tuple[str, str, str]] = {}
        for name, (spec, w) in flat.params.items():
            if "expr" in spec:
                scope = spec.get("_scope", name.rpartition(".")[0] + "." if "." in name else "")
                derived[name] = (spec["expr"], w, scope)
                continue
            if "value" not in spec:
                raise _fail(w, "missing key 'value' (or 'expr' for a derived parameter)")
            v = spec["value"]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise _fail(w, f"'value' must be a number, found {v!r}")
            if not math.isfinite(float(v)):
                raise _fail(w, f"'value' must be a finite number, found {v!r}")
            tol = spec.get("tolerance")
            if tol is not None and (isinstance(tol, bool) or not isinstance(tol, int | float)
                                    or tol < 0):
                raise _fail(w, f"'tolerance' must be a non-negative number, found {tol!r}")
            for key in ("unit", "component", "description"):
                if key in spec and not isinstance(spec[key], str):
                    raise _fail(w, f"{key!r} must be a string, found {spec[key]!r}")
            bg.add_parameter(Parameter(name, float(v), spec.get("unit"), spec.get("component"),
                                       None if tol is None else float(tol),
                                       spec.get("description", "")))
            base_syms[name] = sympy.Symbol(name)
        # states of storage elements
        for name, (_p, spec, _w) in flat.elements.items():
            kind = spec.get("type")
            if kind in ("C", "I"):
                base_syms[state_name(name, ElementKind(kind))] = sympy.Symbol(
                    state_name(name, ElementKind(kind)))
            elif kind in ("IF", "CF"):
                for port in spec.get("ports", []) if isinstance(spec.get("ports"), list) else []:
                    if isinstance(port, str):
                        sn = state_name(name, ElementKind(kind), port)
                        base_syms[sn] = sympy.Symbol(sn)
        for name in flat.inputs:
            base_syms[name] = sympy.Symbol(name)
        # derived parameters: substituted by their expression wherever used
        resolved: dict[str, sympy.Expr] = {}

        def resolve(name: str, stack: tuple[str, ...]) -> sympy.Expr:
            if name in resolved:
                return resolved[name]
            if name in stack:
                raise _fail(derived[name][1], f"derived parameters form a cycle: "
                                              f"{' -> '.join((*stack, name))}")
            text, w, scope = derived[name]
            names = self._scope(scope, {**base_syms, **{k: sympy.Symbol(k) for k in derived}})
            expr = self._expr(text, names, w + ", key 'expr'")
            reps = {s: resolve(s.name, (*stack, name)) for s in expr.free_symbols
                    if s.name in derived}
            for s in expr.free_symbols:
                if s.name in flat.inputs or s.name.startswith(("p_", "q_")) or ".p_" in s.name \
                        or ".q_" in s.name or s.name == "t":
                    raise _fail(w, f"a derived parameter may use parameters only, found {s.name!r}")
            resolved[name] = expr.xreplace(reps)
            return resolved[name]

        for name in derived:
            resolve(name, ())
        self._values = {sympy.Symbol(n): float(q.value) for n, q in bg.parameters.items()}
        for name, expr in resolved.items():
            self._constant(expr, derived[name][1] + ", key 'expr'")
        all_syms = {**base_syms, **{k: v for k, v in resolved.items()}}
        for name, (spec, w, scope) in flat.inputs.items():
            names = self._scope(scope, {k: v for k, v in all_syms.items()
                                        if k in bg.parameters or k in resolved or k == "t"})
            expr = self._expr(spec["expr"], names, w)
            self._constant(expr, w)
            bg.add_input(Input(name, expr, spec.get("unit"), str(spec["expr"]),
                               bool(spec.get("known", True))))
        for name, (p, spec, w) in flat.elements.items():
            bg.add(self._element(name, p, spec, w, all_syms))
        for bname, t, h, w in flat.bonds:
            try:
                bg.connect(t, h, bname)
            except BondGraphError as err:
                raise type(err)(f"{w}: {err}") from None
        for name, (spec, w, diag, _p) in flat.sensors.items():
            try:
                bg.add_sensor(Sensor(name, ElementKind(spec["type"]), spec["at"],
                                     spec.get("unit"), diag))
            except BondGraphError as err:
                raise type(err)(f"{w}: {err}") from None
        return bg

    def _constant(self, expr: sympy.Expr, where: str) -> float | None:
        """The value of an expression at the nominal parameters, if it has no other symbol."""
        values = getattr(self, "_values", {})
        try:
            return constant_value(expr, where, values)
        except BondGraphError as err:
            raise type(err)(str(err)) from None

    def _scope(self, prefix: str, syms: Mapping[str, sympy.Expr]) -> dict[str, sympy.Expr]:
        if not prefix:
            return dict(syms)
        out = {"t": syms["t"]} if "t" in syms else {}
        for k, v in syms.items():
            if k.startswith(prefix):
                out[k[len(prefix):]] = v
        return out

    def _expr(self, text: Any, names: Mapping[str, sympy.Expr], where: str) -> sympy.Expr:
        try:
            return parse_expression(text, names, where=where)
        except BondGraphError as err:
            raise type(err)(str(err)) from None

    def _element(self, name: str, prefix: str, spec: dict[str, Any], w: str,
                 syms: Mapping[str, sympy.Expr]) -> Element:
        kind_text = spec["type"]
        try:
            kind = ElementKind(kind_text)
        except ValueError:
            known = " ".join(k.value for k in ElementKind
                             if k not in (ElementKind.DE, ElementKind.DF))
            raise _fail(w, f"unknown type {kind_text!r} (expected one of {known})") from None
        if kind in (ElementKind.DE, ElementKind.DF):
            local = name.rpartition(".")[2]
            raise _fail(w, "detectors go in the [sensors] table: "
                           f"{local} = {{ type = \"{kind.value}\", at = \"<junction>\" }}")
        es = ELEMENT_SPECS[kind]
        allowed = {"type", "description", "unit", *es.keys}
        if es.law_outputs:
            allowed.add("law")
        if kind in (ElementKind.IF, ElementKind.CF):
            allowed |= {"ports", "matrix"}
        bad = sorted(set(spec) - allowed)
        if bad:
            raise _fail(w, f"type {kind.value} has no key {bad[0]!r} "
                           f"(expected {', '.join(sorted(allowed - {'type'}))})")
        names = self._scope(prefix, syms)
        exprs = {k: self._expr(spec[k], names, f"{w}, key {k!r}") for k in es.keys if k in spec}
        for k, ex in exprs.items():
            v = self._constant(ex, f"{w}, key {k!r}")
            if v is not None and v <= 0 and (kind.value, k) in _POSITIVE_KEYS:
                raise _fail(w, f"key {k!r}: expected a positive value, found {v:g}"
                               + ("" if isinstance(spec[k], int | float) else f" ({spec[k]})"))
        law = None
        if "law" in spec:
            law = self._law(kind, spec["law"], names, w)
        ports: tuple[str, ...] = ()
        matrix = None
        if kind in (ElementKind.IF, ElementKind.CF):
            pl = spec.get("ports")
            if not isinstance(pl, list) or not pl or not all(isinstance(x, str) and _NAME.match(x)
                                                              for x in pl):
                raise _fail(w, "'ports' must be a non-empty list of port names")
            ports = tuple(pl)
            mat = spec.get("matrix")
            if not isinstance(mat, list) or not all(isinstance(r, list) for r in mat):
                raise _fail(w, "'matrix' must be a list of rows")
            matrix = tuple(tuple(self._expr(x, names, f"{w}, matrix[{i}][{j}]")
                                 for j, x in enumerate(row)) for i, row in enumerate(mat))
        unit = spec.get("unit")
        if unit is not None and not isinstance(unit, str):
            raise _fail(w, f"'unit' must be a string, found {unit!r}")
        try:
            return make_element(name, kind, law=law, ports=ports, matrix=matrix, unit=unit, **exprs)
        except BondGraphError as err:
            raise type(err)(f"{w}: {err}") from None

    def _law(self, kind: ElementKind, text: Any, names: Mapping[str, sympy.Expr], w: str) -> Law:
        if not isinstance(text, str) or "=" not in text:
            raise _fail(w, f"'law' must read like \"e = ...\" or \"f = ...\", found {text!r}")
        lhs, _, rhs = text.partition("=")
        out = lhs.strip()
        outs = ELEMENT_SPECS[kind].law_outputs
        if out not in outs:
            raise _fail(w, f"a {kind.value} law gives {' or '.join(outs)}, "
                           f"found {out!r} on the left")
        var = outs[out]
        local = dict(names)
        for v in (var,):
            if v in local:
                raise _fail(w, f"the law variable {v!r} clashes with a declared name")
            local[v] = LAW_SYMBOLS[v]
        expr = self._expr(rhs, local, f"{w}, key 'law'")
        return Law(out, expr, text)


def load_model(path: str | os.PathLike[str], *, library: Sequence[str | os.PathLike[str]] = ()
               ) -> BondGraph:
    """Load a model file (TOML), flattening its capsules, into a validated BondGraph.

    Parameters
    ----------
    path : str or path-like
        The model file.
    library : sequence of path-like
        Extra capsule folders, searched after the model's own folder and before
        ``data/capsules``.

    Returns
    -------
    BondGraph
        The validated model.

    Raises
    ------
    ModelFileError
        If the file is missing, not TOML, or breaks the language (unknown key, type or
        name; bad value).
    ExpressionError
        If an expression uses an unknown name or a forbidden construct.
    BondError, PortError, ElementError
        On structural faults (unknown element in a bond, dangling port, a junction with
        one bond, duplicate names).  Every message starts with the file name.

    Examples
    --------
    >>> bg = load_model(MODEL_DIR / "dc_motor.toml")
    >>> len(bg.elements), len(bg.bonds)
    (9, 8)
    """
    p = Path(path)
    data = _read_toml(p, str(p))
    return _load(data, p, str(p), library)


def loads_model(text: str, *, name: str = "<string>",
                library: Sequence[str | os.PathLike[str]] = ()) -> BondGraph:
    r"""Load a model from TOML text (capsules are looked up in the library).

    Parameters
    ----------
    text : str
        The model, in the language of :func:`load_model`.
    name : str
        Shown in error messages in place of a file name.
    library : sequence of path-like
        Extra capsule folders.

    Returns
    -------
    BondGraph
        The validated model.

    Raises
    ------
    ModelFileError, ExpressionError, BondError, PortError, ElementError
        As :func:`load_model`.

    Examples
    --------
    >>> bg = loads_model('bonds = ["E -> R"]\n[elements]\n'
    ...                  'E = { type = "Se", effort = 1 }\nR = { type = "R", r = 2 }')
    >>> [str(b) for b in bg.bonds]
    ['b1: E -> R']
    """
    if isinstance(text, str) and len(text) > MAX_MODEL_FILE_BYTES:
        raise ModelFileError(f"{name}: the model text is {len(text)} characters, more than "
                             f"the {MAX_MODEL_FILE_BYTES} allowed")
    return _load(_parse_toml(text, name), None, name, library)


def _load(data: dict[str, Any], path: Path | None, where: str,
          library: Sequence[str | os.PathLike[str]]) -> BondGraph:
    lib = [Path(x) for x in library] + [CAPSULE_DIR]
    loader = _Loader(lib, [path.parent if path is not None else Path.cwd()])
    try:
        try:
            loader.collect(data, path, where, "", {}, {}, "", 0)
        except OSError as err:  # a capsule name the file system refuses (too long, ...)
            name = f" {str(err.filename)[:80]!r}" if err.filename else ""
            raise _fail(where, f"cannot look up a capsule{name}: "
                               f"{err.strerror or err}") from None
        if not loader.flat.elements and not loader.flat.bonds:
            what = "the file holds nothing but whitespace or comments" if not data else \
                "no elements and no bonds"
            raise _fail(where, f"empty model: {what} (expected an [elements] table and a "
                               "bonds list)")
        bg = loader.build()
        bg.validate()
    except BondGraphError as err:
        msg = str(err)
        if not msg.startswith(where):
            msg = f"{where}: {msg}"
        try:
            new = type(err)(msg)
        except TypeError:
            new = ModelFileError(msg)
        raise new from None
    return bg
