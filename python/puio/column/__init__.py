"""The distillation column.

:mod:`.model`
    :class:`~puio.Column`: the N-tray model, its Jacobians, steady states and integration.
:mod:`.steady_state`
    The steady-state solver (pseudo-transient continuation) behind ``Column.steady_state``.
:mod:`.reduced`
    :class:`~puio.ReducedColumn`: the reduced and compartment descriptor models and their
    linearisation into descriptor systems and polytopic LPV models.
:mod:`.profile`
    The argument checks every column model shares: a composition profile, ``u = (L, V)``,
    ``d = (F, zF)``.
:mod:`.vle`
    Vapour-liquid equilibria (:class:`~puio.ConstantVolatility`, :class:`~puio.ModifiedRaoult`).
:mod:`.measurements`
    What a sensor reads (compositions or temperatures) and which trays carry one.
:mod:`.sensors`
    Where to put the sensors (:func:`~puio.sensor_layout`).
:mod:`.isolability`
    Whether a layout lets a bank of observers isolate every sensor fault.
"""
