"""The black-box model: the seam between the catenary and the uncertainty quantification.

Model files to specifications (:mod:`~uqcat.model.files`), one deterministic run
(:mod:`~uqcat.model.simulation`), the error space and the facts of the inputs and outputs
(:mod:`~uqcat.model.error_space`), the installed catenary as a black box ``X -> Y``
(:mod:`~uqcat.model.installed_catenary`) and its batched low-fidelity engine
(:mod:`~uqcat.model.batched_engine`). See ``docs/design.md``.
"""
