"""Linear models.

:mod:`.descriptor`
    :class:`~puio.DescriptorSystem`, ``E x' = A x + B u + R d + offset``, ``y = C x``, and its
    structural checks (:class:`~puio.Check`, :class:`~puio.Report`).
:mod:`.polytopic`
    :class:`~puio.PolytopicSystem`, a polytopic LPV family of descriptor systems, and the
    :class:`~puio.MultilinearScheduler` that gives its weights.
"""
