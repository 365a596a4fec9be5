"""The seed paper's diagnosis tasks on an in-line engine's dataset (Section 5.5, Figure 4).

Inputs of every task (Section 5.5, 7.2): the turbocharger speed, the exhaust temperature before
the turbine, the peak pressure of each cylinder, the charge-air pressure and temperature and the
fuel consumption, with the operating conditions (load, ambient temperature) the paper's data
vary over (a classifier without the load cannot tell a 50 % healthy point from a 75 % leaking
one). Test-set sizes and accuracies are the paper's.
"""

from __future__ import annotations

from .svm import Task

#: the sets of inputs a task can learn from: the paper's (Section 5.5), or those and the
#: other temperature sensors of the engine (the exhaust thermocouple after every cylinder,
#: ``Exh_T_cyl<k>``, and after the turbine; models/w8l50df/sensors.csv)
SENSOR_SETS = ("paper", "engine")


def engine_features(cylinders: int = 8, sensors: str = "paper") -> tuple[str, ...]:
    """The inputs of every task: the operating conditions and the channels of ``sensors``
    (:data:`SENSOR_SETS`)."""
    if sensors not in SENSOR_SETS:
        raise ValueError(f"unknown sensor set {sensors!r}; known: {', '.join(SENSOR_SETS)}")
    paper = (
        "load_pct",
        "ambient_T",
        "TC_RPM",
        "Exh_T",
        "CA_P",
        "CA_T",
        "FOC",
        *(f"Pmax_cyl{k}" for k in range(1, cylinders + 1)),
    )
    if sensors == "paper":
        return paper
    return (
        *paper,
        *(f"Exh_T_cyl{k}" for k in range(1, cylinders + 1)),
        "Exh_T_after_turbine",
    )


#: label values of the `seatwin dataset` generator -> the diagnosis JSON's ids
LABEL_ALIASES = {
    "condition": {"anomaly": "anomalous"},
    "fault": {"EV": "ev_leak", "IV": "iv_leak", "EV+IV": "ev_iv_leak", "none": None},
}


def engine_tasks(cylinders: int = 8, sensors: str = "paper") -> dict[str, Task]:
    """Detection (DG1), identification (DG2), isolation of the exhaust and of the intake valve
    leak (DG3) from the inputs of ``sensors`` (:func:`engine_features`), with the dataset
    generator's label values read as the diagnosis ids."""
    from dataclasses import replace

    return {k: replace(t, aliases=LABEL_ALIASES) for k, t in _tasks(cylinders, sensors).items()}


def _tasks(cylinders: int, sensors: str) -> dict[str, Task]:
    f = engine_features(cylinders, sensors)
    return {
        "detection": Task(
            "detection",
            "condition",
            f,
            design="DG1",
            test_size=2000,
            paper_accuracy=0.988,
            description="healthy or anomalous (DG1)",
        ),
        "identification": Task(
            "identification",
            "fault",
            f,
            design="DG2",
            fill="healthy",
            test_size=3000,
            paper_accuracy=0.976,
            description="healthy, EV leak, IV leak or both (DG2)",
        ),
        "isolation_ev": Task(
            "isolation_ev",
            "cylinder",
            f,
            where={"fault": ["ev_leak"]},
            design="DG3",
            test_size=1200,
            paper_accuracy=0.901,
            description="cylinder of an exhaust valve leak (DG3; half the paper's 2400 test rows)",
        ),
        "isolation_iv": Task(
            "isolation_iv",
            "cylinder",
            f,
            where={"fault": ["iv_leak"]},
            design="DG3",
            test_size=1200,
            paper_accuracy=0.918,
            description="cylinder of an intake valve leak (DG3; half the paper's 2400 test rows)",
        ),
    }


ENGINE_TASKS = engine_tasks(8)
