"""Running models and observers in the compiled core: :func:`~puio.simulate` and
:func:`~puio.estimate` (:mod:`.loop`), batches (:mod:`.batch`), the result (:mod:`.result`), the
run driver (:mod:`.driver`), handing objects to the core (:mod:`.lowering`), input signals
(:mod:`.signals`) and the RK4 step limit (:mod:`.step_size`)."""
