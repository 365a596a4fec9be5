"""Anomaly diagnosis on recordings (:mod:`seatwin.models.recordings`): data-driven (SVM) and
model-based (residuals and exact fault signatures of the DAE)."""
