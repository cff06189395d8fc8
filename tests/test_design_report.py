"""The design report: verdicts, the errata of PRODUCT.md section 6 as thesis-vs-derived rows,
files written, and the behaviour on a plant that is not the thesis's."""
from __future__ import annotations

import json

import casadi as ca
import pytest

from models import registry
from models.design.cases import HOLDS, INCONSISTENT, VIOLATED
from models.design.report import design_report
from models.design.symbolic import to_sympy
from models.errors import InputError


def by_equation(report, equation):
    return [c for c in report.checks if c.equation == equation]


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    out = {}
    for block, level in (("dc_motor", "first_order"), ("cart_pendulum", "linear"),
                         ("tracked_vehicle", "skid_dynamic")):
        folder = tmp_path_factory.mktemp(block)
        out[block] = (design_report(registry.create(block, level), folder=folder), folder)
    return out


def test_every_erratum_is_reported_as_thesis_vs_derived(reports):
    equations = {c.equation for r, _ in reports.values() for c in r.errata()}
    for item in ("(3.41)", "(4.32)", "(5.13)", "(6.2)", "(6.12), (6.22)", "(6.26)",
                 "Table 4.1, (4.38)", "(4.35)", "(4.40)-(4.43)"):
        assert item in equations, item
    for r, _ in reports.values():
        for c in r.errata():
            assert c.thesis is not None and c.derived is not None


def test_motor_numbers(reports):
    r, _ = reports["dc_motor"]
    k_15 = [c for c in by_equation(r, "(4.35)") if "15.42" in c.rule][0]
    assert k_15.verdict == INCONSISTENT and k_15.derived == pytest.approx(17.57, abs=0.01)
    k_110 = [c for c in by_equation(r, "(4.35)") if "110" in c.rule][0]
    assert k_110.verdict == HOLDS
    assert by_equation(r, "(4.40)-(4.43)")[0].derived < 0
    drive = by_equation(r, "(3.21)")[0]
    assert drive.verdict == VIOLATED  # the thesis's motor cannot turn its vehicle


def test_pendulum_numbers_and_files(reports):
    r, folder = reports["cart_pendulum"]
    k2 = by_equation(r, "(5.13), (5.22)")[0]
    assert k2.verdict == HOLDS and k2.derived == pytest.approx(103.6, abs=0.05)
    bound = [c for c in by_equation(r, "(5.18)") if "bound" in c.rule][0]
    assert bound.derived == pytest.approx(51.3, abs=0.05)
    pd_545 = by_equation(r, "(5.45)")[0]
    assert pd_545.verdict == INCONSISTENT and pd_545.derived.startswith("unstable")
    data = json.loads((folder / "design_report.json").read_text())
    assert data["plant"] == "cart_pendulum/linear" and len(data["checks"]) == len(r.checks)
    assert (folder / "root_locus.png").stat().st_size > 1000
    assert "thesis value vs derived value" in (folder / "design_report.md").read_text()


def test_tagv_both_readings_of_6_22(reports):
    r, _ = reports["tracked_vehicle"]
    row = by_equation(r, "(6.12), (6.22)")[0]
    assert row.derived == pytest.approx(4.45 / 2, rel=1e-3) and row.thesis == 4.45
    assert by_equation(r, "(6.11), (6.21)")[0].verdict == HOLDS


def test_other_parameters_drop_the_thesis_quotes():
    r = design_report(registry.create("cart_pendulum", "linear"), parameters={"M": 3.0})
    assert all(c.thesis is None and c.verdict == "not applicable" for c in r.checks
               if c.kind == "thesis")
    assert any(c.kind == "rule" and c.verdict == HOLDS for c in r.checks)
    k2 = by_equation(r, "(5.13), (5.22)")[0]
    assert k2.derived == pytest.approx(3.0 * 0.5 * 13.66**2 / 2 + 3.1 * 9.81 / 2)


def test_unknown_plant_is_an_input_error():
    with pytest.raises(InputError, match="no design rules"):
        design_report(registry.create("gearbox", "ideal"))
    with pytest.raises(InputError):
        design_report(registry.create("cart_pendulum", "linear"), parameters={"mass": 1.0})


def test_piecewise_resolves_at_the_nominal_point():
    v, vmax = ca.SX.sym("v"), ca.SX.sym("v_max")
    clipped = ca.fmin(ca.fmax(v, -vmax), vmax)
    assert str(to_sympy(clipped, nominal={"v": 3.0, "v_max": 24.0})[0]) == "v"
    assert str(to_sympy(clipped, nominal={"v": 30.0, "v_max": 24.0})[0]) == "v_max"
