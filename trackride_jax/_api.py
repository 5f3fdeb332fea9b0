"""The public API of trackride_jax, imported by ``trackride_jax/__init__.py`` (see there).

Importing this module switches JAX to float64 (``jax_enable_x64``) before anything else. The
names are grouped as the API reference groups them (one page per task, ``docs/api/``), and
``__all__`` lists them in that order.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)


# -- Model: the vehicle and its equations ------------------------------------------------------
from .model._vehicle import Vehicle as Vehicle
from .model._vehicle import VEHICLE_FIELDS as VEHICLE_FIELDS
from .model._vehicle import paper_vehicle as paper_vehicle
from .outputs._batch import stack_vehicles as stack_vehicles
from .outputs._batch import unstack_vehicles as unstack_vehicles
from .model._static import static_equilibrium as static_equilibrium
from .model._static import StaticEquilibrium as StaticEquilibrium
from .model._system import static_wheel_loads as static_wheel_loads
from .outputs._metrics import modal_analysis as modal_analysis
from .outputs._metrics import ModalTable as ModalTable
from .model._static import mode_properties as mode_properties
from .model._static import ModeProperties as ModeProperties
from .solvers._covariance import check_stationary as check_stationary
from .model._system import linear_system as linear_system
from .model._protocol import VehicleModel as VehicleModel
from .model._protocol import register_vehicle_model as register_vehicle_model
from .model._protocol import VEHICLE_MODELS as VEHICLE_MODELS
from .model._protocol import vehicle_model_class as vehicle_model_class
from .model._protocol import ParameterSpec as ParameterSpec
from .model._protocol import Coordinate as Coordinate
from .model._protocol import Contact as Contact
from .model._protocol import SecondOrderSystem as SecondOrderSystem
from .model._system import LinearSystem as LinearSystem
from .model._system import vehicle_state_space as vehicle_state_space
from .model._system import StateSpace as StateSpace
from .model._system import augmented_system as augmented_system
from .solvers._covariance import forcing_matrix as forcing_matrix
from .model._system import mass_damping_stiffness as mass_damping_stiffness
from .model._system import state_labels as state_labels

# -- Terrain models and measured profiles ------------------------------------------------------
from .model._terrain import TerrainModel as TerrainModel
from .model._terrain import Terrain as Terrain
from .model._terrain import paper_terrain as paper_terrain
from .model._iso8608 import ISO8608Terrain as ISO8608Terrain
from .model._iso8608 import ISO_CLASSES as ISO_CLASSES
from .model._iso8608 import iso_class_of as iso_class_of
from .model._exponential import ExponentialTerrain as ExponentialTerrain
from .analysis._mobility import terrain_roughness as terrain_roughness
from .model._profile_fit import fit_profile as fit_profile
from .model._profile_fit import ProfileFit as ProfileFit

# -- Responses: rms, covariance, PSDs, batches -------------------------------------------------
from .outputs._response import rms_hull_accelerations as rms_hull_accelerations
from .outputs._response import HullAccelerations as HullAccelerations
from .solvers._forcing import FORMULATIONS as FORMULATIONS
from .solvers._covariance import stationary_covariance as stationary_covariance
from .outputs._response import rms_outputs as rms_outputs
from .model._system import hull_acceleration_rows as hull_acceleration_rows
from .outputs._registry import pitch_acceleration_row as pitch_acceleration_row
from .outputs._metrics import station_acceleration_rows as station_acceleration_rows
from .outputs._metrics import wheel_acceleration_rows as wheel_acceleration_rows
from .outputs._metrics import suspension_deflection_rows as suspension_deflection_rows
from .outputs._metrics import dynamic_wheel_load_rows as dynamic_wheel_load_rows
from .outputs._registry import resolve_stations as resolve_stations
from .outputs._psd import frequency_response as frequency_response
from .outputs._psd import output_psd as output_psd
from .outputs._ride_response import ride_response as ride_response
from .outputs._ride_response import RideResponse as RideResponse
from .outputs._diagnostics import plausibility_warnings as plausibility_warnings
from .outputs._batch import sweep_hull_accelerations as sweep_hull_accelerations
from .outputs._batch import sweep_rms_outputs as sweep_rms_outputs
from .outputs._batch import sharded_sweep_hull_accelerations as sharded_sweep_hull_accelerations

# -- Ride metrics and the output registry ------------------------------------------------------
from .outputs._metrics import iso_weighted_rms as iso_weighted_rms
from .outputs._metrics import ISOWeightedRMS as ISOWeightedRMS
from .outputs._metrics import comfort_reaction as comfort_reaction
from .outputs._metrics import absorbed_power as absorbed_power
from .outputs._metrics import rms_station_acceleration as rms_station_acceleration
from .outputs._metrics import rms_wheel_acceleration as rms_wheel_acceleration
from .outputs._metrics import rms_suspension_deflection as rms_suspension_deflection
from .outputs._metrics import travel_exceedance_probability as travel_exceedance_probability
from .outputs._metrics import wheel_load as wheel_load
from .outputs._metrics import WheelLoad as WheelLoad
from .outputs._metrics import ride_metric as ride_metric
from .outputs._metrics import ride_metrics as ride_metrics
from .outputs._metrics import metric_psd as metric_psd
from .outputs._metrics import metric_psd_one_sided_hz as metric_psd_one_sided_hz
from .outputs._metrics import PSD_METRICS as PSD_METRICS
from .outputs._registry import OUTPUTS as OUTPUTS
from .outputs._registry import OutputSpec as OutputSpec
from .outputs._registry import get_output as get_output
from .outputs._registry import register_output as register_output
from .outputs._registry import unregister_output as unregister_output

# -- Mobility: the ride-limiting speed ---------------------------------------------------------
from .analysis._mobility import ride_limiting_speed as ride_limiting_speed
from .analysis._mobility import RideLimitingSpeed as RideLimitingSpeed
from .analysis._mobility import mobility_curve as mobility_curve
from .analysis._mobility import MobilityCurve as MobilityCurve

# -- Courses: the ride over a measured profile -------------------------------------------------
from .analysis._course import make_course as make_course
from .analysis._course import Course as Course
from .analysis._course import simulate_course as simulate_course
from .analysis._course import CourseSimulation as CourseSimulation
from .analysis._course import CourseHistory as CourseHistory
from .analysis._course import predict_course as predict_course
from .analysis._course import CoursePrediction as CoursePrediction
from .analysis._course import course_ride_limiting_speed as course_ride_limiting_speed
from .analysis._course import CourseRideLimit as CourseRideLimit

# -- Suspension tuning -------------------------------------------------------------------------
from .analysis.tuning import TuningProblem as TuningProblem
from .analysis.tuning import MissionProfile as MissionProfile
from .analysis.tuning import tune as tune
from .analysis.tuning import TuningResult as TuningResult
from .analysis.tuning import TuningHistory as TuningHistory
from .analysis.tuning import TuningMetrics as TuningMetrics
from .analysis.tuning import StepInfo as StepInfo
from .analysis.tuning import ConstraintReport as ConstraintReport
from .analysis.tuning import ConstraintStatus as ConstraintStatus
from .analysis.tuning import Measure as Measure
from .analysis.tuning import OutputMeasure as OutputMeasure
from .analysis.tuning import HullMeasure as HullMeasure
from .analysis.tuning import IsoMeasure as IsoMeasure
from .analysis.tuning import Constraint as Constraint
from .analysis.tuning import TravelLimit as TravelLimit
from .analysis.tuning import WheelLoadLimit as WheelLoadLimit
from .analysis.tuning import HullFrequencyLimit as HullFrequencyLimit
from .analysis.tuning import WheelDampingLimit as WheelDampingLimit
from .analysis.tuning import StopTravel as StopTravel
from .analysis.tuning import HullSagLimit as HullSagLimit
from .analysis.tuning import PitchTrimLimit as PitchTrimLimit
from .analysis.tuning import StopContactLimit as StopContactLimit
from .analysis.tuning import pareto_curve as pareto_curve
from .analysis.tuning import ParetoCurve as ParetoCurve
from .analysis.tuning import ISO_SEAT_PITCH_FACTOR as ISO_SEAT_PITCH_FACTOR

# -- Sensitivity -------------------------------------------------------------------------------
from .analysis._sensitivity import sensitivities as sensitivities
from .analysis._sensitivity import Sensitivities as Sensitivities
from .analysis._sensitivity import rank_parameters as rank_parameters
from .analysis._sensitivity import RankedParameter as RankedParameter
from .analysis._sensitivity import top_parameters as top_parameters
from .report._sensitivity import summary_sentences as summary_sentences
from .report._sensitivity import sensitivity_report_markdown as sensitivity_report_markdown
from .analysis._sensitivity import jacobian_rows as jacobian_rows

# -- Solvers and errors ------------------------------------------------------------------------
from .solvers._lyapunov import DEFAULT_SOLVER as DEFAULT_SOLVER
from .solvers._lyapunov import solve_continuous_lyapunov as solve_continuous_lyapunov
from .solvers._lyapunov import LyapunovSolver as LyapunovSolver
from .solvers._lyapunov import Auto as Auto
from .solvers._lyapunov import Modal as Modal
from .solvers._lyapunov import BartelsStewart as BartelsStewart
from .solvers._lyapunov import Kronecker as Kronecker
from .solvers._methods import ModalForm as ModalForm
from .solvers._methods import BlockElimination as BlockElimination
from .solvers._methods import PerDesign as PerDesign
from .solvers._forcing import Expm as Expm
from .solvers._status import Status as Status
from .solvers._solution import Solution as Solution
from ._errors import InvalidParameterError as InvalidParameterError
from ._errors import NotStationaryError as NotStationaryError
from ._errors import ModalIllConditionedError as ModalIllConditionedError
from ._errors import SolveInaccurateError as SolveInaccurateError
from ._errors import Float64Required as Float64Required
from ._errors import AllWavelengthRoughnessWarning as AllWavelengthRoughnessWarning

# -- Files -------------------------------------------------------------------------------------
from .io import load_vehicle as load_vehicle
from .io import load_terrain as load_terrain
from .io import save_terrain as save_terrain
from .io import VehicleFileError as VehicleFileError
from .io import TerrainFileError as TerrainFileError

# -- Verification and the paper study ----------------------------------------------------------
from .verify._frequency import frequency_domain_variance as frequency_domain_variance
from .verify._montecarlo import monte_carlo_rms as monte_carlo_rms
from .verify._montecarlo import MonteCarloEstimate as MonteCarloEstimate
from .verify._montecarlo import simulate_time_history as simulate_time_history
from .verify._montecarlo import TimeHistory as TimeHistory
from .analysis._paper_study import paper_study as paper_study
from .analysis._paper_study import PaperStudy as PaperStudy
from .report._paper_study import paper_study_report as paper_study_report
from .report._paper_study import claims_headline as claims_headline

# -- Nonlinear dampers and stops ---------------------------------------------------------------
from .model._suspension_elements import DamperCurve as DamperCurve
from .model._suspension_elements import BumpStop as BumpStop
from .model._suspension_elements import ReboundStop as ReboundStop
from .model._suspension_elements import NonlinearSuspension as NonlinearSuspension
from .outputs._linearisation import linearise as linearise
from .outputs._linearisation import Linearisation as Linearisation
from .outputs._linearisation import LinearisationNotConvergedError as LinearisationNotConvergedError
from .outputs._linearisation import deflection_rate_rows as deflection_rate_rows
from .analysis._damper_tuning import tune_damper as tune_damper
from .analysis._damper_tuning import DamperTuning as DamperTuning
from .verify._nonlinear_simulation import simulate_nonlinear as simulate_nonlinear
from .verify._nonlinear_simulation import NonlinearSimulation as NonlinearSimulation
from .io import load_suspension as load_suspension

# -- The two-track model: roll and two profiles ------------------------------------------------
from .model._two_track import TwoTrackVehicle as TwoTrackVehicle
from .model._two_track import from_pitch_plane as from_pitch_plane
from .model._two_track import two_track_paper_vehicle as two_track_paper_vehicle
from .model._two_track import iso2631_vector_sum as iso2631_vector_sum
from .model._two_track_terrain import TwoTrackTerrain as TwoTrackTerrain
from .model._two_track_terrain import Coherence as Coherence
from .model._two_track_terrain import IdenticalTracks as IdenticalTracks
from .model._two_track_terrain import IndependentTracks as IndependentTracks
from .model._two_track_terrain import IsotropicCoherence as IsotropicCoherence
from .model._two_track_terrain import AmmonBormannCoherence as AmmonBormannCoherence
from .outputs._two_track import two_track_output_variance as two_track_output_variance

from . import _compat as _compat  # noqa: E402  (the 0.1 module paths, once every module is imported)

_compat.install("trackride_jax")

__all__ = [
    # Model: the vehicle and its equations
    "Vehicle", "VEHICLE_FIELDS", "paper_vehicle", "stack_vehicles", "unstack_vehicles",
    "static_equilibrium", "StaticEquilibrium", "static_wheel_loads", "modal_analysis", "ModalTable",
    "mode_properties", "ModeProperties", "check_stationary", "linear_system", "VehicleModel",
    "register_vehicle_model", "VEHICLE_MODELS", "vehicle_model_class", "ParameterSpec",
    "Coordinate", "Contact", "SecondOrderSystem", "LinearSystem", "vehicle_state_space",
    "StateSpace", "augmented_system", "forcing_matrix", "mass_damping_stiffness", "state_labels",
    # Terrain models and measured profiles
    "TerrainModel", "Terrain", "paper_terrain", "ISO8608Terrain", "ISO_CLASSES", "iso_class_of",
    "ExponentialTerrain", "terrain_roughness", "fit_profile", "ProfileFit",
    # Responses: rms, covariance, PSDs, batches
    "rms_hull_accelerations", "HullAccelerations", "FORMULATIONS", "stationary_covariance",
    "rms_outputs", "hull_acceleration_rows", "pitch_acceleration_row", "station_acceleration_rows",
    "wheel_acceleration_rows", "suspension_deflection_rows", "dynamic_wheel_load_rows",
    "resolve_stations", "frequency_response", "output_psd", "ride_response", "RideResponse",
    "plausibility_warnings", "sweep_hull_accelerations", "sweep_rms_outputs",
    "sharded_sweep_hull_accelerations",
    # Ride metrics and the output registry
    "iso_weighted_rms", "ISOWeightedRMS", "comfort_reaction", "absorbed_power",
    "rms_station_acceleration", "rms_wheel_acceleration", "rms_suspension_deflection",
    "travel_exceedance_probability", "wheel_load", "WheelLoad", "ride_metric", "ride_metrics",
    "metric_psd", "metric_psd_one_sided_hz", "PSD_METRICS", "OUTPUTS", "OutputSpec", "get_output",
    "register_output", "unregister_output",
    # Mobility: the ride-limiting speed
    "ride_limiting_speed", "RideLimitingSpeed", "mobility_curve", "MobilityCurve",
    # Courses: the ride over a measured profile
    "make_course", "Course", "simulate_course", "CourseSimulation", "CourseHistory",
    "predict_course", "CoursePrediction", "course_ride_limiting_speed", "CourseRideLimit",
    # Suspension tuning
    "TuningProblem", "MissionProfile", "tune", "TuningResult", "TuningHistory", "TuningMetrics",
    "StepInfo", "ConstraintReport", "ConstraintStatus", "Measure", "OutputMeasure", "HullMeasure",
    "IsoMeasure", "Constraint", "TravelLimit", "WheelLoadLimit", "HullFrequencyLimit",
    "WheelDampingLimit", "StopTravel", "HullSagLimit", "PitchTrimLimit", "StopContactLimit", "pareto_curve",
    "ParetoCurve", "ISO_SEAT_PITCH_FACTOR",
    # Sensitivity
    "sensitivities", "Sensitivities", "rank_parameters", "RankedParameter", "top_parameters",
    "summary_sentences", "sensitivity_report_markdown", "jacobian_rows",
    # Solvers and errors
    "DEFAULT_SOLVER", "solve_continuous_lyapunov", "LyapunovSolver", "Auto", "Modal",
    "BartelsStewart", "Kronecker", "ModalForm", "BlockElimination", "PerDesign", "Expm", "Status",
    "Solution", "InvalidParameterError", "NotStationaryError", "ModalIllConditionedError",
    "SolveInaccurateError", "Float64Required", "AllWavelengthRoughnessWarning",
    # Files
    "load_vehicle", "load_terrain", "save_terrain", "VehicleFileError", "TerrainFileError",
    # Verification and the paper study
    "frequency_domain_variance", "monte_carlo_rms", "MonteCarloEstimate", "simulate_time_history",
    "TimeHistory", "paper_study", "PaperStudy", "paper_study_report", "claims_headline",
    # Nonlinear dampers and stops
    "DamperCurve", "BumpStop", "ReboundStop", "NonlinearSuspension", "linearise", "Linearisation",
    "LinearisationNotConvergedError", "deflection_rate_rows", "tune_damper", "DamperTuning",
    "simulate_nonlinear", "NonlinearSimulation", "load_suspension",
    # The two-track model: roll and two profiles
    "TwoTrackVehicle", "two_track_paper_vehicle", "from_pitch_plane", "iso2631_vector_sum", "TwoTrackTerrain", "Coherence",
    "IdenticalTracks", "IndependentTracks", "IsotropicCoherence", "AmmonBormannCoherence",
    "two_track_output_variance",
]
