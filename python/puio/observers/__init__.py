"""Observers: the front door :func:`~puio.design_observer` (:mod:`.design`); the polytopic PI
observer of an LPV model (:mod:`.pi`), its designs (:mod:`.pi_design`) and its file (:mod:`.pi_file`);
the nonlinear PI observer that runs the column model (:mod:`.nonlinear`), its file
(:mod:`.nonlinear_file`), its region (:mod:`.region`), its designs
(:mod:`.nonlinear_design`) and its certificate over the region (:mod:`.certificate`); and what they
share: what each estimates (:mod:`.formulation`), ``U E + M C = I`` (:mod:`.gain_matrices`), the
LMIs (:mod:`.lmi`), the Riccati equation (:mod:`.riccati`), the guarantees a Lyapunov matrix gives
(:mod:`.guarantees`) and how a front routes its options to a method (:mod:`.routing`)."""
