"""The distillation column: vapour-liquid equilibria (:mod:`.vle`), the N-tray model with its
steady states (:mod:`.model`), the reduced and compartment descriptor models with their
linearisation (:mod:`.reduced`), what a sensor reads (:mod:`.measurements`) and where to put the
sensors (:mod:`.sensors`)."""
