"""Symbolic design checks of the thesis, acting on a block's equations.

* :mod:`models.design.symbolic`: CasADi -> sympy, linearisation with symbolic parameters;
* :mod:`models.design.energy`: beta, Gamma, alpha by term matching and k(lambda) of (4.20);
* :mod:`models.design.limits`: prime-mover limits (4.36)-(4.50) and drive sizing (3.21);
* :mod:`models.design.sensitivity`: sensitivity constraints (5.14)-(5.18), (5.32)-(5.42),
  (6.13)-(6.19) by implicit differentiation of the sliding condition;
* :mod:`models.design.lyapunov`: the candidate (4.21) and its derivative (4.22)-(4.26);
* :mod:`models.design.linearize`, :mod:`models.design.root_locus`: state space, poles, damping,
  root locus and stability boundary of a closed loop;
* :mod:`models.design.report`: the design report (markdown + JSON + plots).
"""
