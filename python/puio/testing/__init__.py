"""Yardsticks for tests and benchmarks: the pure-numpy reference of the compiled core
(:mod:`.reference`) and the extended Kalman filter a practitioner would write (:mod:`.ekf`)."""
