"""Bond-graph drawings and signal plots: file formats, notation, legibility, API errors.

The notation checked is Karnopp, Margolis and Rosenberg's (*System Dynamics*, 5th ed.,
sec. 4.1 and 5.1): one half-arrow per bond at its head (positive power from tail to head)
and one causal stroke per bond, across the end that receives the effort.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from bg_core.causality import assign_causality
from bg_core.draw import draw_bond_graph, element_label, plot_signals
from bg_core.equations import derive_state_equations
from bg_core.examples import load_example, rlc_ladder
from bg_core.exceptions import BondGraphWarning, DataError
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.simulate import SimulationResult, simulate
from bg_core.types import Causality

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# Two instances of a small capsule (an RL branch with a current sensor) on one source,
# into a shared load: capsule prefixes, nesting of names, a fan-out and a fan-in.
BRANCH = textwrap.dedent("""
    bonds = ["j -> R_s", "j -> L_s"]
    [model]
    name = "branch"
    [parameters]
    Rs = { value = 0.5, unit = "ohm" }
    Ls = { value = 1e-3, unit = "H" }
    [elements]
    j = { type = "1" }
    R_s = { type = "R", r = "Rs" }
    L_s = { type = "I", i = "Ls" }
    [ports]
    p = "j"
    [sensors]
    i = { type = "Df", at = "j", unit = "A" }
""")
TWO_BRANCHES = textwrap.dedent("""
    bonds = ["U -> bus", "bus -> C_f", "bus -> a.p", "bus -> b.p", "a.p -> out", "b.p -> out",
             "out -> R_load"]
    [model]
    name = "two_branches"
    [parameters]
    Cf = { value = 1e-3, unit = "F" }
    Rload = { value = 2.0, unit = "ohm" }
    [inputs]
    U = { expr = "10", unit = "V" }
    [elements]
    U = { type = "Se", effort = "U" }
    bus = { type = "0" }
    C_f = { type = "C", c = "Cf" }
    out = { type = "0" }
    R_load = { type = "R", r = "Rload" }
    [submodels.a]
    capsule = "branch"
    [submodels.b]
    capsule = "branch"
    [sensors]
    u = { type = "De", at = "bus", unit = "V" }
""")


# A traction chain in the shape of an EMU motor car, 62 elements: a supply capsule, two
# drives (inverter legs, a nested three-phase motor capsule, gearbox, wheel and adhesion)
# and the car they both push.  Fan-out to the drives and the phases, fan-in at the shaft
# and at the car, nested capsule prefixes (drive1.motor.L_sa).
PHASES = "abc"
MOTOR = "\n".join([
    "bonds = [" + ", ".join(f'"j_{p} -> R_s{p}", "j_{p} -> L_s{p}", "j_{p} -> G_{p}", '
                             f'"G_{p} -> shaft"' for p in PHASES)
    + ', "shaft -> J_r", "shaft -> R_b"]',
    "[parameters]", "Rs = 0.05", "Ls = 2e-3", "K = 2.0", "J = 5.0", "b = 0.1",
    "[elements]",
    *(f'j_{p} = {{ type = "1" }}\nR_s{p} = {{ type = "R", r = "Rs" }}\n'
      f'L_s{p} = {{ type = "I", i = "Ls" }}\nG_{p} = {{ type = "GY", r = "K" }}'
      for p in PHASES),
    'shaft = { type = "1" }', 'J_r = { type = "I", i = "J" }', 'R_b = { type = "R", r = "b" }',
    "[ports]", *(f'{p} = "j_{p}"' for p in PHASES), 'shaft = "shaft"',
    "[sensors]", *(f'i_{p} = {{ type = "Df", at = "j_{p}", unit = "A" }}' for p in PHASES),
    'w_m = { type = "Df", at = "shaft", unit = "rad/s" }',
])
DRIVE = "\n".join([
    "bonds = [" + ", ".join(f'"bus -> S_{p}", "S_{p} -> motor.{p}"' for p in PHASES)
    + ', "motor.shaft -> G", "G -> j_w", "j_w -> J_w", "j_w -> R_g", "j_w -> W", '
      '"W -> slip", "slip -> R_adh"]',
    "[parameters]", "m = 0.4", "ig = 0.2", "Jw = 50.0", "Rg = 1.0", "rw = 0.45", "Radh = 1e5",
    "[inputs]", *(f'm_{p} = "1 + m*sin(31.4*t + {k * 2.094})"' for k, p in enumerate(PHASES)),
    "[elements]", 'bus = { type = "0" }',
    *(f'S_{p} = {{ type = "MTF", n = "m_{p}" }}' for p in PHASES),
    'G = { type = "TF", n = "ig" }', 'j_w = { type = "1" }', 'J_w = { type = "I", i = "Jw" }',
    'R_g = { type = "R", r = "Rg" }', 'W = { type = "TF", n = "rw" }', 'slip = { type = "0" }',
    'R_adh = { type = "R", r = "Radh" }',
    "[submodels.motor]", 'capsule = "motor"',
    "[ports]", 'dc = "bus"', 'rail = "slip"',
])
SUPPLY = textwrap.dedent("""
    bonds = ["U_cat -> j_l", "j_l -> R_l", "j_l -> L_l", "j_l -> bus", "bus -> C_f"]
    [parameters]
    U0 = 1500.0
    Rl = 0.1
    Ll = 5e-3
    Cf = 5e-3
    [inputs]
    U_cat = { expr = "U0", unit = "V" }
    [elements]
    U_cat = { type = "Se", effort = "U_cat" }
    j_l = { type = "1" }
    R_l = { type = "R", r = "Rl" }
    L_l = { type = "I", i = "Ll" }
    bus = { type = "0" }
    C_f = { type = "C", c = "Cf" }
    [ports]
    dc = "bus"
    [sensors]
    u_dc = { type = "De", at = "bus", unit = "V" }
""")
CAR = textwrap.dedent("""
    bonds = ["supply.dc -> drive1.dc", "supply.dc -> drive2.dc", "drive1.rail -> car",
             "drive2.rail -> car", "car -> M", "car -> R_drag", "car -> F_grade"]
    [model]
    name = "motor_car"
    [parameters]
    Mc = 4e4
    Rd = 100.0
    [inputs]
    F_grade = { expr = "1000", unit = "N" }
    [elements]
    car = { type = "1" }
    M = { type = "I", i = "Mc" }
    R_drag = { type = "R", r = "Rd" }
    F_grade = { type = "Se", effort = "F_grade" }
    [submodels.supply]
    capsule = "supply"
    [submodels.drive1]
    capsule = "drive"
    [submodels.drive2]
    capsule = "drive"
    [sensors]
    v = { type = "Df", at = "car", unit = "m/s" }
""")

# Every model shipped in data/models (the EMU models among them) and the ones above.
SHIPPED = sorted(p.stem for p in MODEL_DIR.glob("*.toml"))
MODEL_NAMES = ["ladder_12", "two_branches", "motor_car", *SHIPPED]


@pytest.fixture(scope="module")
def capsule_model(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("capsules")
    (d / "branch.toml").write_text(BRANCH)
    (d / "two_branches.toml").write_text(TWO_BRANCHES)
    return load_model(d / "two_branches.toml")


@pytest.fixture(scope="module")
def motor_car(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("traction")
    for name, text in (("motor", MOTOR), ("drive", DRIVE), ("supply", SUPPLY), ("car", CAR)):
        (d / f"{name}.toml").write_text(text)
    return load_model(d / "car.toml")


@pytest.fixture(scope="module")
def drawn(capsule_model, motor_car):
    """Each model with its causality and drawing, made on first use."""
    cache: dict[str, tuple] = {}

    def get(name):
        if name not in cache:
            if name in SHIPPED:
                bg = load_model(MODEL_DIR / f"{name}.toml")
            else:
                bg = {"ladder_12": rlc_ladder(12), "two_branches": capsule_model,
                      "motor_car": motor_car}[name]
            ca = assign_causality(bg)
            cache[name] = (bg, ca, draw_bond_graph(bg, ca))
        return cache[name]

    return get


def svg_texts(path: Path) -> list[str]:
    root = ET.parse(path).getroot()
    ns = "{http://www.w3.org/2000/svg}"
    return ["".join(t.itertext()) for t in root.iter(f"{ns}text")]


def text_boxes(fig):
    """Display-space bounding boxes of every text written in the figure."""
    renderer = fig.canvas.get_renderer()
    texts = [t for ax in fig.axes for t in ax.texts] + list(fig.texts)
    return [(t.get_text(), t.get_window_extent(renderer)) for t in texts
            if t.get_visible() and t.get_text()]


def segment_hits_box(p, q, box) -> bool:
    """Whether segment pq crosses the open rectangle ``box = (x0, y0, x1, y1)``."""
    t0, t1 = 0.0, 1.0
    dx, dy = q[0] - p[0], q[1] - p[1]
    for d, lo, hi, s in ((dx, box[0], box[2], p[0]), (dy, box[1], box[3], p[1])):
        if abs(d) < 1e-12:
            if not lo < s < hi:
                return False
            continue
        a, b = (lo - s) / d, (hi - s) / d
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
        if t0 >= t1:
            return False
    return True


# -- import hygiene -----------------------------------------------------------------------
def test_import_does_not_load_matplotlib():
    code = ("import sys, bg_core, bg_core.draw; "
            "bad = [m for m in ('matplotlib', 'pandas') if m in sys.modules]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, f"imported at module level: {res.stdout.strip()}"


# -- files ----------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".png", ".svg", ".pdf"])
def test_draw_writes_the_requested_format(tmp_path, suffix):
    out = tmp_path / f"dc{suffix}"
    fig = draw_bond_graph(load_example("dc_motor"), path=out)
    assert fig.bg_drawing is not None
    data = out.read_bytes()
    assert len(data) > 1000
    if suffix == ".png":
        assert data.startswith(PNG_MAGIC)
    elif suffix == ".svg":
        assert ET.fromstring(data).tag == "{http://www.w3.org/2000/svg}svg"
    else:
        assert data.startswith(b"%PDF")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary left"


def test_svg_is_deterministic(tmp_path):
    bg = load_example("two_tank")
    draw_bond_graph(bg, path=tmp_path / "a.svg")
    draw_bond_graph(bg, path=tmp_path / "b.svg")
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


def test_dc_motor_labels_in_svg_text(tmp_path):
    """The labels an engineer expects, kept as text (searchable, editable) in the SVG."""
    out = tmp_path / "dc.svg"
    draw_bond_graph(load_example("dc_motor"), path=out)
    texts = svg_texts(out)
    for label in ("Se:U", "R:R_a", "I:L_a", "GY:K", "I:J_r", "R:R_b", "Se:T_L",
                  "Df:i_a", "Df:w"):
        assert label in texts, label
    assert texts.count("1") == 2  # the two 1-junctions


@pytest.mark.parametrize("name", ["two_tank", "ladder_12"])
def test_every_element_label_in_svg_text(tmp_path, name):
    bg = load_example(name) if name != "ladder_12" else rlc_ladder(12)
    out = tmp_path / f"{name}.svg"
    draw_bond_graph(bg, path=out)
    texts = svg_texts(out)
    for el in bg.elements.values():
        assert element_label(el.kind, el.name) in texts, el.name
    for s in bg.sensors.values():
        assert f"{s.kind.value}:{s.name}" in texts


def test_capsule_boxes_and_local_labels(tmp_path, capsule_model):
    out = tmp_path / "caps.svg"
    fig = draw_bond_graph(capsule_model, path=out)
    d = fig.bg_drawing
    assert set(d.groups) == {"a", "b"}
    assert d.labels["a.L_s"].get_text() == "I:L_s"
    assert d.sensors["b.i"].get_text() == "Df:i"
    texts = svg_texts(out)
    assert {"a", "b", "I:L_s", "R:R_s", "Se:U", "C:C_f", "R:R_load"} <= set(texts)
    # each capsule's box holds its elements and no element of the other capsule
    renderer = fig.canvas.get_renderer()
    for g, patches in d.groups.items():
        bb = patches[0].get_window_extent(renderer)
        for n, t in d.labels.items():
            c = t.get_window_extent(renderer)
            inside = bb.x0 <= c.x0 and c.x1 <= bb.x1 and bb.y0 <= c.y0 and c.y1 <= bb.y1
            assert inside == n.startswith(f"{g}."), (g, n)
    unshaded = draw_bond_graph(capsule_model, capsules=False).bg_drawing
    assert not unshaded.groups and unshaded.labels["a.L_s"].get_text() == "I:a.L_s"


def test_nested_capsules(motor_car, tmp_path):
    bg = motor_car
    assert len(bg.elements) >= 50
    out = tmp_path / "car.svg"
    d = draw_bond_graph(bg, path=out).bg_drawing
    assert set(d.groups) == {"supply", "drive1", "drive2", "drive1.motor", "drive2.motor"}
    texts = svg_texts(out)
    assert texts.count("motor") == 2 and "drive1" in texts  # inner boxes titled locally
    assert texts.count("I:L_sa") == 2
    # the inner box lies inside the outer one; instances of one capsule share a colour
    fig = d.labels["car"].figure
    renderer = fig.canvas.get_renderer()
    inner = d.groups["drive1.motor"][0].get_window_extent(renderer)
    outer = d.groups["drive1"][0].get_window_extent(renderer)
    assert outer.x0 < inner.x0 and inner.x1 < outer.x1 and outer.y0 < inner.y0 < inner.y1 < outer.y1
    assert d.groups["drive1"][0].get_facecolor() == d.groups["drive2"][0].get_facecolor()
    assert d.groups["drive1"][0].get_facecolor() != d.groups["supply"][0].get_facecolor()


# -- notation -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_one_half_arrow_and_one_stroke_per_bond(drawn, name):
    bg, ca, fig = drawn(name)
    d = fig.bg_drawing
    names = {b.name for b in bg.bonds}
    assert set(d.bonds) == set(d.half_arrows) == set(d.strokes) == names
    # and nothing else drawn as lines: bond, barb and stroke per bond, one line per sensor
    (ax,) = fig.axes
    assert len(ax.lines) == 3 * len(bg.bonds) + len(bg.sensors)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_half_arrow_at_head_and_stroke_at_causal_end(drawn, name):
    bg, ca, fig = drawn(name)
    d = fig.bg_drawing
    for b in bg.bonds:
        path = d.paths[b.name]
        tail, head = d.positions[b.tail.element], d.positions[b.head.element]
        assert math.dist(path[0], tail) < math.dist(path[0], head), b.name
        assert math.dist(path[-1], head) < math.dist(path[-1], tail), b.name
        xs, ys = d.half_arrows[b.name].get_data()
        assert (xs[0], ys[0]) == pytest.approx(path[-1]), b.name  # barb tip at the head
        sx, sy = d.strokes[b.name].get_data()
        centre = ((sx[0] + sx[1]) / 2, (sy[0] + sy[1]) / 2)
        end, nxt = ((path[-1], path[-2]) if ca.causality[b.name] is Causality.HEAD
                    else (path[0], path[1]))
        assert centre == pytest.approx(end), b.name
        stroke = np.subtract((sx[1], sy[1]), (sx[0], sy[0]))
        bond = np.subtract(nxt, end)
        assert abs(np.dot(stroke, bond)) < 1e-9, f"{b.name}: stroke not perpendicular"


def test_derivative_storage_is_marked():
    bg = load_example("two_inertias")
    ca = assign_causality(bg)
    assert ca.derivative
    d = draw_bond_graph(bg, ca).bg_drawing
    for n, t in d.labels.items():
        assert (t.get_color() != "black") == (n in ca.derivative), n


def test_acausal_drawing_has_no_strokes():
    bg = load_example("dc_motor")
    d = draw_bond_graph(bg, causality=False).bg_drawing
    assert not d.strokes and len(d.half_arrows) == len(bg.bonds)


def test_causal_conflict_draws_without_strokes_and_warns():
    bg = loads_model(textwrap.dedent("""
        bonds = ["E1 -> j", "E2 -> j", "j -> C1"]
        [parameters]
        c = 1.0
        [inputs]
        E1 = "1"
        E2 = "2"
        [elements]
        E1 = { type = "Se", effort = "E1" }
        E2 = { type = "Se", effort = "E2" }
        j = { type = "0" }
        C1 = { type = "C", c = "c" }
    """))
    with pytest.warns(BondGraphWarning, match="without causal strokes: causal conflict"):
        d = draw_bond_graph(bg).bg_drawing
    assert not d.strokes and len(d.bonds) == 3


# -- legibility -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_no_text_overlaps(drawn, name):
    _, _, fig = drawn(name)
    boxes = text_boxes(fig)
    for i, (ta, a) in enumerate(boxes):
        for tb, b in boxes[i + 1:]:
            ov = min(a.x1, b.x1) - max(a.x0, b.x0), min(a.y1, b.y1) - max(a.y0, b.y0)
            assert min(ov) <= 0.5, f"{name}: {ta!r} overlaps {tb!r}"


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_bonds_do_not_cross_other_labels(drawn, name):
    """A bond or signal line passes only through the labels at its own two ends."""
    bg, _, fig = drawn(name)
    d = fig.bg_drawing
    renderer = fig.canvas.get_renderer()
    dpi = fig.dpi
    rects = {}
    for key, t in [*d.labels.items(), *((f"sensor:{k}", t) for k, t in d.sensors.items())]:
        bb = t.get_window_extent(renderer)
        rects[key] = (bb.x0 / dpi, bb.y0 / dpi, bb.x1 / dpi, bb.y1 / dpi)
    lines = [(b.name, d.paths[b.name], {b.tail.element, b.head.element}) for b in bg.bonds]
    for s, line in d.signals.items():
        xs, ys = line.get_data()
        lines.append((s, list(zip(xs, ys, strict=True)), {bg.sensors[s].at, f"sensor:{s}"}))
    for what, pts, ends in lines:
        for key, r in rects.items():
            if key in ends:
                continue
            for p, q in zip(pts, pts[1:], strict=False):
                assert not segment_hits_box(p, q, r), f"{name}: {what} crosses {key}"


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_bonds_meet_an_element_at_distinct_angles(drawn, name):
    """At a busy junction each bond end, with its barb and stroke, stays apart."""
    bg, _, fig = drawn(name)
    d = fig.bg_drawing
    for n in bg.elements:
        dirs = []
        for b in bg.bonds_of(n):
            p = d.paths[b.name]
            a, c = (p[0], p[1]) if b.tail.element == n else (p[-1], p[-2])
            dirs.append((b.name, math.degrees(math.atan2(c[1] - a[1], c[0] - a[0]))))
        for i, (b1, a1) in enumerate(dirs):
            for b2, a2 in dirs[i + 1:]:
                gap = abs((a1 - a2 + 180.0) % 360.0 - 180.0)
                assert gap >= 35.0, f"{name}: {b1} and {b2} meet {n} {gap:.0f} deg apart"


@pytest.mark.parametrize("name", ["two_branches", "motor_car",
                                  *(m for m in SHIPPED if "emu" in m)])
def test_capsule_boxes_do_not_overlap(drawn, name):
    _, _, fig = drawn(name)
    renderer = fig.canvas.get_renderer()
    ext = {g: ps[0].get_window_extent(renderer) for g, ps in fig.bg_drawing.groups.items()}
    for g in ext:
        for h in ext:
            if g < h and not (g.startswith(f"{h}.") or h.startswith(f"{g}.")):
                a, b = ext[g], ext[h]
                assert (min(a.x1, b.x1) <= max(a.x0, b.x0)
                        or min(a.y1, b.y1) <= max(a.y0, b.y0)), f"{g} overlaps {h}"


def test_large_ladder_is_wrapped_and_scales():
    small = draw_bond_graph(rlc_ladder(2)).get_size_inches()
    mid = draw_bond_graph(rlc_ladder(12)).get_size_inches()
    big = draw_bond_graph(rlc_ladder(40)).get_size_inches()
    assert small[0] * small[1] < mid[0] * mid[1] < big[0] * big[1]
    assert big[0] <= 18.0, "rows are wrapped to a readable width"
    assert 1.0 <= big[0] / big[1] <= 3.0
    flat = draw_bond_graph(rlc_ladder(12), layout="layered").get_size_inches()
    assert flat[0] > mid[0] and flat[1] < mid[1]


def test_large_ladder_has_no_overlaps():
    bg = rlc_ladder(40)
    fig = draw_bond_graph(bg)
    boxes = sorted(text_boxes(fig), key=lambda tb: tb[1].x0)
    for i, (ta, a) in enumerate(boxes):  # sweep in x
        for tb, b in boxes[i + 1:]:
            if b.x0 >= a.x1:
                break
            assert min(a.y1, b.y1) - max(a.y0, b.y0) <= 0.5, f"{ta!r} overlaps {tb!r}"
    assert len(fig.bg_drawing.strokes) == len(bg.bonds) == 201


# -- errors ---------------------------------------------------------------------------------
def test_draw_errors(tmp_path):
    bg = load_example("dc_motor")
    with pytest.raises(DataError, match=r"layout 'spring': expected 'auto' or 'layered'"):
        draw_bond_graph(bg, layout="spring")
    with pytest.raises(DataError, match=r"dc\.jpg'.*expected a \.png or \.svg or \.pdf"):
        draw_bond_graph(bg, path=tmp_path / "dc.jpg")
    partial = _without(assign_causality(bg), "b8")
    with pytest.raises(DataError, match=r"causal assignment has no bond 'b8' of model "
                                        r"'dc_motor'"):
        draw_bond_graph(bg, partial)


def _without(ca, bond):
    from dataclasses import replace
    from types import MappingProxyType

    return replace(ca, causality=MappingProxyType(
        {k: v for k, v in ca.causality.items() if k != bond}))


# -- signals --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dc_result():
    bg = load_example("dc_motor")
    return simulate(derive_state_equations(bg, assign_causality(bg)), 1.0, n_points=201)


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_plot_signals_one_panel_per_unit(tmp_path, dc_result, suffix):
    out = tmp_path / f"sim{suffix}"
    fig = plot_signals(dc_result, out)
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) if suffix == ".png" else b"<svg" in data[:2000]
    assert [ax.get_ylabel() for ax in fig.axes] == ["current [A]", "angular speed [rad/s]"]
    assert [ax.get_xlabel() for ax in fig.axes] == ["", "time [s]"]
    assert [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes] == [
        ["i_a"], ["w"]]
    assert all(ax.xaxis.get_gridlines()[0].get_visible() for ax in fig.axes)
    shared = fig.axes[0].get_shared_x_axes()
    assert shared.joined(fig.axes[0], fig.axes[1])


def test_plot_signals_from_frame_and_columns(dc_result):
    df = dc_result.to_frame()
    fig = plot_signals(df)
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "flux linkage [Wb]", "angular momentum [N·m·s]", "current [A]",
        "angular speed [rad/s]"]
    fig = plot_signals(dc_result, columns=["w", "i_a", "p_L_a"], title="run 1")
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "angular speed [rad/s]", "current [A]", "flux linkage [Wb]"]
    assert fig.get_suptitle() == "run 1"


def test_plot_signals_states_when_no_outputs():
    res = _result(("q_C1", "q_C2"), ("m^3", "m^3"), outputs=())
    fig = plot_signals(res)
    assert len(fig.axes) == 1 and fig.axes[0].get_ylabel() == "volume [m³]"
    assert len(fig.axes[0].lines) == 2


def test_plot_signals_groups_phases_and_caps_lines():
    names = ("m1.i_a", "m1.i_b", "m1.i_c", "m2.i_a", "m2.i_b", "m2.i_c", "m1.w", "m2.w")
    units = ("A",) * 6 + ("rad/s",) * 2
    res = _result(names, units)
    fig = plot_signals(res)
    assert [len(ax.lines) for ax in fig.axes] == [6, 2]
    styles = {line.get_label(): (line.get_color(), line.get_linestyle())
              for line in fig.axes[0].lines}
    assert styles["m1.i_a"][0] == styles["m2.i_a"][0]  # same phase, same colour
    assert styles["m1.i_a"][1] != styles["m2.i_a"][1]  # other capsule, other style
    fig = plot_signals(res, max_lines=3)  # one motor per panel
    assert [[x.get_label() for x in ax.lines] for ax in fig.axes] == [
        ["m1.i_a", "m1.i_b", "m1.i_c"], ["m2.i_a", "m2.i_b", "m2.i_c"], ["m1.w", "m2.w"]]


def test_plot_signals_shows_solver_failure():
    res = _result(("x",), ("m",), status=-2, message="the state became non-finite")
    fig = plot_signals(res)
    assert "solver stopped" in fig.get_suptitle()
    assert "non-finite" in fig.get_suptitle()


def test_plot_signals_errors(dc_result):
    with pytest.raises(DataError, match=r"no signal 'torque' \(have: p_L_a, p_J_r, i_a, w\)"):
        plot_signals(dc_result, columns=["torque"])
    with pytest.raises(DataError, match="nothing to plot"):
        plot_signals(_result((), (), outputs=()))
    with pytest.raises(DataError, match=r"expected a SimulationResult or a DataFrame"):
        plot_signals({"x": [1, 2]})
    with pytest.raises(DataError, match=r"sim\.gif'.*expected a \.png or \.svg or \.pdf"):
        plot_signals(dc_result, "sim.gif")


def _result(names, units, outputs=None, status=0, message=""):
    t = np.linspace(0.0, 1.0, 11)
    x = np.column_stack([np.sin(t + k) for k in range(len(names))]) if names else \
        np.zeros((11, 0))
    if outputs is None:
        return SimulationResult("toy", t, (), np.zeros((11, 0)), tuple(names), x,
                                dict(zip(names, units, strict=True)), status, message)
    return SimulationResult("toy", t, tuple(names), x, (), np.zeros((11, 0)),
                            dict(zip(names, units, strict=True)), status, message)


# -- command line ---------------------------------------------------------------------------
def test_cli_draw_and_simulate_plot(tmp_path):
    exe = Path(sys.executable).with_name("prognosis")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "prognosis.cli"]
    res = subprocess.run([*cmd, "draw", "dc_motor", "--out", str(tmp_path / "dc.png")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "dc.png").read_bytes().startswith(PNG_MAGIC)
    res = subprocess.run([*cmd, "simulate", "dc_motor", "--t-end", "1", "--plot",
                          str(tmp_path / "sim.svg")], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert "current [A]" in svg_texts(tmp_path / "sim.svg")
