"""ocp: FES stimulation-schedule design by optimal control, on top of neuromech.

    import neuromech as nm, ocp
    p = nm.load_preset("quadriceps"); muscle = nm.Muscle.from_parameters(p)
    target = ocp.Target.trapezoid(0.5, rise_s=0.4, hold_s=0.6, fall_s=0.3, duration_s=1.6, scale="max")
    design = ocp.StimulationDesign(muscle, p, target, train=ocp.PulseTrain(30, 20.0, 0.0),
                                   decision=["intensity"], objective={"tracking": 1.0, "charge": 0.01})
    res = design.solve()     # raises neuromech.SolverError (with IPOPT's status) on failure
    print(res.summary()); res.to_csv("schedule.csv"); res.forces_to_csv("forces.csv"); res.plot("fes.png")

Modules: :mod:`ocp.targets` (target curves), :mod:`ocp.model` (the smoothed ON/OFF-pool surrogate
built from neuromech's step functions), :mod:`ocp.design` (the multiple-shooting NLP, IPOPT, exact
re-simulation), :mod:`ocp.cli` (``neuromech design-fes CONFIG.toml -o schedule.csv``).
``ocp`` imports neuromech, never the reverse.
"""
from .design import (DECISIONS, HESSIANS, OBJECTIVES, DesignResult, PulseTrain, Schedule, SolverOptions,
                     StimulationDesign)
from .model import Surrogate, SurrogateOptions
from .targets import Target

__all__ = ["DECISIONS", "HESSIANS", "OBJECTIVES", "DesignResult", "PulseTrain", "Schedule", "SolverOptions",
           "StimulationDesign", "Surrogate", "SurrogateOptions", "Target"]
