"""neuromech: the multiscale Hill-type motor-unit muscle model (CasADi), simulated fast.

The flow, one module a stage::

    parameters (presets, TOML)  ->  Muscle (anatomy)  ->  spike trains (recruitment / loaders)
        ->  calcium (eq 5-8)  ->  mechanics (eq 9-26)  ->  Result (to_csv, plot)

Quick start::

    import neuromech as nm
    p = nm.load_preset("fusion_M1")
    muscle = nm.Muscle.from_parameters(p)
    stim = nm.Stimulation.from_trains([nm.Train(onset_s=0.02, duration_s=1.0, frequency_Hz=50,
                                                 intensity_mA=3.15)], p)
    result = nm.simulate(muscle, stim.spike_trains(muscle, p), p, duration_s=1.5)
    result.to_csv("force.csv"); result.plot("force.png")
"""
from typing import TYPE_CHECKING

from .lazy import lazy_exports
from .version import __version__  # noqa: F401

if TYPE_CHECKING:  # for readers and type checkers; at run time each name loads on first use
    from .engine.joint import JointMuscle, simulate_joint
    from .engine.simulate import simulate
    from .errors import InputError, PhysicalDomainError, SolverError
    from .inference.predict import predict_force
    from .inference.reconstruction import leave_one_out, reconstruct_pool
    from .io.result import Result
    from .io.spikes import SpikeTrains
    from .model.anatomy import Muscle
    from .model.biomod import load_skeleton
    from .model.description import ModelDescription, describe
    from .model.recruitment import Drive, Stimulation, Train, voluntary_spike_trains
    from .model.twitch import simulate_twitch
    from .parameters import TYPES, Parameters, list_presets, load_preset

#: each public name and the module that defines it: ``import neuromech`` loads none of them (numpy
#: and CasADi included), the first use of a name loads its module (neuromech.lazy)
_EXPORTS = {
    "JointMuscle": "engine.joint", "simulate_joint": "engine.joint",
    "simulate": "engine.simulate",
    "InputError": "errors", "PhysicalDomainError": "errors", "SolverError": "errors",
    "predict_force": "inference.predict",
    "leave_one_out": "inference.reconstruction", "reconstruct_pool": "inference.reconstruction",
    "Result": "io.result",
    "SpikeTrains": "io.spikes",
    "Muscle": "model.anatomy",
    "load_skeleton": "model.biomod",
    "ModelDescription": "model.description", "describe": "model.description",
    "Drive": "model.recruitment", "Stimulation": "model.recruitment", "Train": "model.recruitment",
    "voluntary_spike_trains": "model.recruitment",
    "simulate_twitch": "model.twitch",
    "TYPES": "parameters", "Parameters": "parameters", "list_presets": "parameters",
    "load_preset": "parameters",
}

__all__ = [
    "Muscle", "InputError", "PhysicalDomainError", "SolverError", "TYPES", "Parameters", "list_presets", "load_preset",
    "Drive", "Stimulation", "Train", "voluntary_spike_trains", "Result", "simulate", "SpikeTrains",
    "simulate_twitch", "reconstruct_pool", "predict_force", "leave_one_out", "JointMuscle", "simulate_joint",
    "load_skeleton", "ModelDescription", "describe",
]
lazy_exports(__name__, _EXPORTS)
