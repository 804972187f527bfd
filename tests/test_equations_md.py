"""generated/EQUATIONS.md numbers and orders the Euler-Lagrange equations as the paper does.

The paper's eq. (32) orders the coordinates ``q = (x_c, y_c, alpha, theta, gamma_L,
gamma_R)``: its (44)-(49) are the x_c, y_c, alpha, theta, gamma_L and gamma_R equations,
and its Q_3 (eq. 36) is the pitch force, Q_4 (eq. 37) the yaw one. These tests read the
tags of the committed file (not the derivation), so a mislabelled equation fails here.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "generated" / "EQUATIONS.md").read_text(encoding="utf-8")

_TAGGED = re.compile(r"^\$\$ (?P<body>.*) \\tag\{(?P<tag>[^}]+)\} \$\$$", re.M)


def tagged():
    """``{tag: equation text}`` of every ``$$ ... \\tag{n} $$`` line, each tag once."""
    found = [(m["tag"], m["body"]) for m in _TAGGED.finditer(TEXT)]
    tags = [t for t, _ in found]
    assert len(tags) == len(set(tags)), f"a tag is used twice: {tags}"
    return dict(found)


def matrix_rows(latex):
    """The rows of the single ``\\begin{matrix} ... \\end{matrix}`` in ``latex``, each split at ``&``."""
    body = re.search(r"\\begin\{matrix\}(.*)\\end\{matrix\}", latex).group(1)
    return [[cell.strip() for cell in row.split("&")] for row in body.split(r"\\")]


EQ = tagged()

ALPHA_INERTIA = r"I_y \ddot{\alpha}"
GRAVITY = r"L g m \sin{\left(\alpha \right)}"
THETA_WHEEL_INERTIA = r"\frac{M d^{2} \ddot{\theta}}{2}"


def test_the_euler_lagrange_equations_are_tagged_44_to_49_in_order():
    order = [m["tag"] for m in _TAGGED.finditer(TEXT) if m["tag"] in {"44", "45", "46", "47", "48", "49"}]
    assert order == ["44", "45", "46", "47", "48", "49"]


def test_46_is_the_alpha_equation():
    """Paper (46): the pitch equation, ``alpha'' (m L^2 + I_y) ... - m g L sin(alpha)``."""
    eq46 = EQ["46"]
    assert ALPHA_INERTIA in eq46 and r"L^{2} m \ddot{\alpha}" in eq46
    assert GRAVITY in eq46
    assert THETA_WHEEL_INERTIA not in eq46 and r"\tau_{d}" not in eq46
    assert eq46.endswith("= 0"), "the pitch equation carries no multiplier (a_{j,alpha} = 0)"


def test_47_is_the_theta_equation():
    """Paper (47): the yaw equation, ``0.5 theta'' M d^2 + ... = -lambda_1 d/2 + lambda_2 d/2``."""
    eq47 = EQ["47"]
    assert THETA_WHEEL_INERTIA in eq47 and r"2 K \ddot{\theta}" in eq47
    assert r"\tau_{d}" in eq47
    assert ALPHA_INERTIA not in eq47 and GRAVITY not in eq47
    assert eq47.endswith(r"= - \frac{d \lambda_{1}}{2} + \frac{d \lambda_{2}}{2}")


@pytest.mark.parametrize("tag, term", [("44", r"\ddot{x}"), ("45", r"\ddot{y}"),
                                       ("48", r"J \ddot{\gamma}_{L}"), ("49", r"J \ddot{\gamma}_{R}")])
def test_the_other_equations_keep_their_coordinate(tag, term):
    assert term in EQ[tag]


def test_the_coordinates_are_listed_in_the_paper_order():
    assert r"Over $q = (x_c, y_c, \alpha, \theta, \gamma_L, \gamma_R)$ (eq. 32)" in TEXT


def test_the_generalized_forces_are_in_the_paper_order():
    """Q over (x_c, y_c, alpha, theta, gamma_L, gamma_R): (34), (35), (36), (37), (38), (39)."""
    Q = [row[0] for row in matrix_rows(EQ["34-39"])]
    assert len(Q) == 6
    assert Q[0] == r"F_{d} \cos{\left(\theta \right)}"                 # (34) x_c
    assert Q[1] == r"F_{d} \sin{\left(\theta \right)}"                 # (35) y_c
    assert r"L F_{d} \cos{\left(\alpha \right)}" in Q[2]               # (36) alpha: F_d's moment,
    assert r"- \tau_{L} - \tau_{R}" in Q[2]                            #   the motors' reaction
    assert Q[3] == r"\tau_{d}"                                         # (37) theta
    assert r"+ \tau_{L}" in Q[4] and r"\gamma}_{L}" in Q[4]            # (38) gamma_L
    assert r"+ \tau_{R}" in Q[5] and r"\gamma}_{R}" in Q[5]            # (39) gamma_R


def test_the_constraint_matrix_columns_follow_the_same_order():
    """a_{j,i} of (41)-(43): the track d/2 multiplies theta' (4th column), nothing alpha' (3rd)."""
    rows = matrix_rows(EQ["41-43"])
    assert [len(row) for row in rows] == [6, 6, 6]
    assert [row[2] for row in rows] == ["0", "0", "0"]
    assert [row[3] for row in rows] == [r"- \frac{d}{2}", r"\frac{d}{2}", "0"]


def test_the_errata_rows_for_46_and_47_describe_the_equations_tagged_so():
    """The errata quote the printed (46) as the pitch equation and (47) as the yaw one."""
    errata = {cells[0]: cells for cells in (line.split(" | ") for line in TEXT.splitlines() if line.startswith("| ("))}
    assert r"-2\dot\alpha c" in errata["| (46)"][2]
    assert r"Md^2" in errata["| (47)"][1] and r"\ddot\theta" in errata["| (47)"][2]
