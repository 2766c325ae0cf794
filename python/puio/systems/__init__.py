"""Linear models: descriptor systems ``E x' = A x + B u + R d``, ``y = C x`` (:mod:`.descriptor`)
and polytopic LPV families of them with their schedulers (:mod:`.polytopic`)."""
