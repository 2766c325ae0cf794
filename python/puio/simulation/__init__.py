"""Running models and observers in the compiled core.

:mod:`.loop`
    :func:`~puio.simulate`: a plant, and an observer on its measurements, integrated together.
:mod:`.recorded`
    :func:`~puio.estimate`: an observer alone over recorded ``(t, u, y)``.
:mod:`.batch`
    :func:`~puio.simulate_many`: many scenarios in parallel.
:mod:`.result`
    :class:`~puio.SimulationResult`, what every run returns.
:mod:`.observer_checks`
    What both check of an observer before its run (its start, its RK4 step).
:mod:`.lowering`
    Plants and observers handed to the compiled objects of ``puio._core``.
:mod:`.driver`
    The step grid, the noise and the call of the compiled loop.
:mod:`.signals`
    Input signals (constants, callables, arrays) sampled on the step grid.
:mod:`.step_size`
    The RK4 step limit of a set of eigenvalues (:func:`~puio.rk4_max_step`).
"""
