"""Observers: the front door :func:`~puio.design_observer` (:mod:`.design`), the polytopic PI
observer of an LPV model (:mod:`.pi`), the nonlinear PI observer that runs the column model
(:mod:`.nonlinear`), what each estimates (:mod:`.formulation`) and the LMIs (:mod:`.lmi`)."""
