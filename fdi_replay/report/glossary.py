"""The words a report uses, explained once (shown in every report and in the README)."""

from __future__ import annotations

__all__ = ["GLOSSARY"]

#: (term, explanation), in the order a reader meets them
GLOSSARY: tuple[tuple[str, str], ...] = (
    (
        "residual r",
        "What the model cannot explain, per joint, in N·m: the generalized-momentum observer "
        "compares the commanded torque with the torque the robot's motion needed. Without a "
        "fault r stays near zero; an actuator fault u_f makes r follow it as a first-order lag "
        "(ṙ = K (u_f − r), time constant 1/K). The report plots the filtered residual (the one "
        "the thresholds are applied to) as a line and the raw residual as a faint band.",
    ),
    (
        "threshold",
        "The |r| level above which an event starts, per joint and possibly varying in time "
        "(wide at the start, tightening as the adaptive schemes settle, plus a margin "
        "proportional to the applied torque for model uncertainty).",
    ),
    (
        "warning vs fault",
        "Two levels: an event is a warning while |r| is above the warning threshold (a fraction "
        "of the fault threshold) and becomes a fault once it reaches the fault threshold. Only "
        "fault events make a joint's verdict 'fault'; warnings are listed, collapsed.",
    ),
    (
        "peak",
        "The largest |r| of an event, with its sign, in N·m: how big the fault looked.",
    ),
    (
        "mean",
        "The average of r over an event, in N·m; for a bias it is close to the bias b.",
    ),
    (
        "fit b and c",
        "The event's type comes from fitting the residual over the event with fault models: "
        "b is a constant torque offset (bias, u_f = b, N·m); c is the share of the commanded "
        "torque that is lost (u_f = c·u: c ≈ 0.5 is a 50 % loss of power, c ≈ 1 a total "
        "failure). R² says how much of the residual the chosen model explains (1 = all); "
        "below the evidence bar the type is 'unknown' and the best candidate is named.",
    ),
    (
        "delay",
        "Time from a true fault's start to its detection (with a truth file), in s; the "
        "residual's lag 1/K and the filtering set a lower bound.",
    ),
    (
        "isolation",
        "A fault is isolated when it is found on the joint that has it and not on the others "
        "(each residual depends on its own joint's fault only, so a correct model isolates).",
    ),
    (
        "model mismatch",
        "A joint whose residual is off from the first sample, before any fault could have "
        "started: the robot model does not fit the log (wrong robot, parameters, joint map or "
        "torque scale). Its events are not fault evidence; identify a model from a healthy "
        "log (fdi-replay identify) and run again.",
    ),
    (
        "scheme",
        "The residual generator: nominal (fixed model), adaptive (one shared adapted parameter "
        "vector) or adapt-detect (one parameter copy per joint, the paper's scheme; the "
        "verdict uses it when it was run).",
    ),
)
