"""Worked studies: the paper's examples (:mod:`.examples`), the nonlinear-vs-LPV comparison
(:mod:`.compare`), ``puio reproduce`` (:mod:`.reproduce`: one function per study, its numbers from
:mod:`.metrics`, its figures drawn by :mod:`.figures`), ``puio scale`` (:mod:`.scale`) and the plots
of simulation results (:mod:`.plots`)."""
