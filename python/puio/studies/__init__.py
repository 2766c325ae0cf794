"""Worked studies: the paper's examples (:mod:`.examples`), the nonlinear-vs-LPV comparison
(:mod:`.compare`), ``puio reproduce`` (:mod:`.reproduce`), ``puio scale`` (:mod:`.scale`) and the
figures (:mod:`.plots`)."""
