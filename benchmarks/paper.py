"""The paper's operating points and error scenarios, shared by the benchmark scripts.

From "Stochastic Monte Carlo simulations of the pantograph-catenary dynamic interaction to
allow for uncertainties introduced during catenary installation". A script imports it as
``from paper import UPLIFT_N`` (``python benchmarks/<script>.py`` puts this folder first on
the module path).
"""

from __future__ import annotations

#: the speeds of section 6.3 [km/h] and the static uplift force F_up [N] at each
UPLIFT_N = {200.0: 114.07, 250.0: 138.33, 300.0: 168.47}

#: the scenarios of section 6.1: each one's errors as a study's ``[errors]`` table (the
#: standard deviations [m] of section 4: dropper length sigma_1, spacing sigma_2, support
#: height sigma_3) and how a support height error moves the cantilever (section 4.3; (c')
#: moves the steady arms only, 3b)
SCENARIOS = {
    "a": ({"dropper_length": 6.6e-3}, "common"),
    "b": ({"dropper_spacing": 0.02}, "common"),
    "c": ({"support_height": 0.02}, "common"),
    "c'": ({"support_height": 0.02}, "steady_arm_only"),
    "d": ({"dropper_length": 6.6e-3, "support_height": 0.02}, "common"),
}
