"""Scenario design and dataset generation: the FMECA anomaly table, the DG1-DG3 designs and
labelled datasets in the recordings format (:mod:`seatwin.models.recordings`)."""
