"""The paper's equation numbers behind the LaTeX labels pdav cites (``# eq:cld_1``).

pdav's code cites equations by the labels of the paper's LaTeX source; readers of the
printed paper see numbers. :data:`EQUATIONS` maps each label to the printed number and a
one-line meaning; docs/equations.md is the same table. The numbers were derived from the
LaTeX by ``tools/equation_numbers.py`` (IEEEeqnarray rows, sub-numbers, the appendix
continuing the count) and checked by hand; ``tests/test_equation_numbers.py`` re-derives
them when the paper's source is at hand.

Labels the code uses that the paper spells differently: ``eq:iso`` and ``eq:expm`` (the
paper's labels are ``iso`` and ``expm``), ``eq:solreexp_as_printed`` (pdav's name for
eq:solreexp read exactly as printed, beside its corrected form).
"""

from __future__ import annotations

__all__ = ["EQUATIONS", "number", "cite"]

#: label -> (printed number without parentheses, one-line meaning)
EQUATIONS: dict[str, tuple[str, str]] = {
    "eq:q": ("1", "pointing direction q = R e3"),
    "eq:eom": ("2", "rigid-body equations of motion, (2a) and (2b)"),
    "eq:eom_1": ("2a", "Euler's equation: J w_dot + w x J w = u + M_p - (d e3) x m g R^T E3"),
    "eq:eom_2": ("2b", "attitude kinematics R_dot = R S(w)"),
    "eq:dq": ("3", "pointing kinematics q_dot = S(R w) q = R S(w) e3"),
    "eq:psi": ("4", "pointing error function Psi = 1 - q^T q_d"),
    "eq:eq": ("5", "pointing error vector e_q = R^T S(q_d) q (body)"),
    "eq:eo": ("6", "angular velocity error e_w = w - R^T R_d w_d (body)"),
    "eq:u": ("7", "the control law, (7a)-(7d)"),
    "eq:u_1": (
        "7a",
        "control torque u = J (-eta alpha - (Lambda+Psi) e_q_dot - Psi_dot e_q - gamma s)/eta - f",
    ),
    "eq:S": ("7d", "sliding variable s = (Lambda + Psi) e_q + eta e_w"),
    "eq:cld": ("8", "closed-loop dynamics, (8a) and (8b)"),
    "eq:cld_1": ("8a", "closed-loop angular acceleration (the plant terms cancelled by the law)"),
    "eq:cld_2": ("8b", "closed-loop pointing kinematics q_dot = R S(w) e3"),
    "eq:cle": ("9", "closed-loop equilibria: desired (q_d, w_d) and antipodal (-q_d, -w_d) families"),
    "eq:V": ("10", "Lyapunov function V = s^T s / 2"),
    "eq:gains": ("11", "the paper's gains Lambda = 25e6, eta = 12e3, gamma = 500"),
    "eq:Ji": ("12", "the paper's inertia matrix J (kg m^2)"),
    "eq:del_q": ("13", "perturbed pointing q(eps) = exp(eps S(xi)) q"),
    "eq:delR": ("14", "perturbed attitude R(eps) = exp(eps S(xi)) R"),
    "eq:delo": ("15", "perturbed body rate w(eps) = w + eps dw"),
    "eq:delq": ("16", "first variation of q: delta q = S(xi) q"),
    "eq:Ddelq": ("17", "time derivative of the variation: delta q_dot = S(xi_dot) q + S(xi) q_dot"),
    "eq:Ddelqalt": ("18", "delta q_dot from the variation of eq:cld_2"),
    "eq:Ddelqint_1": ("19", "the two forms equated: S(xi_dot) q = S(R dw) q"),
    "eq:Ddelqint_2": ("20", "xi_dot normal to q, solved with S(q)"),
    "eq:Ddelqint_3": ("21", "xi_dot = q q^T S(R w) xi + (I - q q^T) R dw (tangency q . xi = 0)"),
    "eq:Ddelo": ("22", "variation of the closed-loop angular acceleration, delta w_dot"),
    "eq:mat": ("23", "the linearization x_dot = A x, x = (xi, dw), with blocks Xi and Omega"),
    "eq:constr": ("24", "constraint C x = [q^T 0] x = 0 (xi tangent to the sphere)"),
    "eq:des": ("26", "the desired equilibrium (e3, w_d e3), w_d = 1000 rad/s"),
    "eq:anti": ("27", "the antipodal equilibrium (-e3, -w_d e3)"),
    "eq:null": ("29", "null space of C: span{e1, e2, e4, e5, e6}"),
    "eq:sol": ("30", "modal solution of the linearization at the desired equilibrium"),
    "eq:solre": ("32", "the modal solution written with real parts"),
    "eq:solreexp": ("33", "the real modal solution expanded in cos/sin of mu_k t"),
    "eq:solreexp_as_printed": ("33", "eq:solreexp exactly as printed (pdav's name for the literal reading)"),
    "eq:omegaeuler": ("34", "Euler 3-1-3 angle rates from the body rates"),
    "eq:linspin": ("35", "linearized spin perturbation dw_3 = a_4 exp(lambda_4 t)"),
    "eq:psiaprox": ("36", "propeller angle psi(t) ~ w_d t + psi_0 near the desired equilibrium"),
    "eq:inprecest": ("37", "nutation rate theta_dot from the linear modes"),
    "eq:freqest": ("39", "nutation frequency estimate f_n ~ (w_d + mu_1) / (2 pi)"),
    "eq:wsloc": ("40", "local stable manifold of the antipodal equilibrium"),
    "eq:stman": ("41", "global stable manifold: the backward flow of the local one"),
    "eq:elocs": ("42", "initial points on the local stable eigenspace of the antipodal equilibrium"),
    "eq:dmet": ("43", "distance d = Psi(q1, q2) + norm(w1 - w2) on S^2 x R^3"),
    "eq:deslocs": ("44", "initial points near the desired equilibrium (eps = 1e-6, varsigma = 1e-7)"),
    "eq:iso": ("45", "hat map S(r) and its inverse (paper label 'iso')"),
    "eq:expm": ("46", "Rodrigues: exp(eps S(xi)) = I + S sin eps + S^2 (1 - cos eps) (paper label 'expm')"),
    "eq:dpsi": ("47", "Psi_dot = (R e_q) . (R e_w)"),
    "eq:deq": ("48", "e_q_dot = R^T (q_d_dot x q + q_d x q_dot) - S(w) e_q"),
    "eq:deqe": ("49", "perturbed pointing error e_q^eps"),
    "eq:Ddeqe": ("50", "perturbed pointing error rate e_q_dot^eps"),
    "eq:deoe": ("51", "perturbed rate error e_w^eps = dw - R^T S(R_d w_d) xi"),
}


def number(label: str) -> str:
    """The printed number of ``label`` in parentheses, e.g. ``number("eq:cld_1") == "(8a)"``.

    Raises ``KeyError`` for a label that is not in :data:`EQUATIONS`.
    """
    return f"({EQUATIONS[label][0]})"


def cite(label: str) -> str:
    """``"eq:cld_1 (8a)"``: the label with its printed number, for text a person reads.

    A label pdav does not know is returned unchanged (text stays readable; the test suite
    checks that every label in the source is known).
    """
    return f"{label} {number(label)}" if label in EQUATIONS else label
