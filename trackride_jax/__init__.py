"""trackride_jax: exact, differentiable stationary ride response of tracked vehicles.

Importing the package switches JAX to float64 (``jax_enable_x64``); every public function
refuses to run if it is switched off again.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .outputs._batch import sharded_sweep_hull_accelerations as sharded_sweep_hull_accelerations
from .outputs._batch import stack_vehicles as stack_vehicles
from .outputs._batch import sweep_hull_accelerations as sweep_hull_accelerations
from .outputs._batch import sweep_rms_outputs as sweep_rms_outputs
from .outputs._batch import unstack_vehicles as unstack_vehicles
from .solvers._covariance import check_stationary as check_stationary
from .solvers._covariance import forcing_matrix as forcing_matrix
from .solvers._covariance import stationary_covariance as stationary_covariance
from ._errors import Float64Required as Float64Required
from ._errors import AllWavelengthRoughnessWarning as AllWavelengthRoughnessWarning
from ._errors import InvalidParameterError as InvalidParameterError
from ._errors import ModalIllConditionedError as ModalIllConditionedError
from ._errors import SolveInaccurateError as SolveInaccurateError
from ._errors import NotStationaryError as NotStationaryError
from .solvers._forcing import FORMULATIONS as FORMULATIONS
from .verify._frequency import frequency_domain_variance as frequency_domain_variance
from .verify._frequency import frequency_response as frequency_response
from .verify._frequency import output_psd as output_psd
from .solvers._lyapunov import Auto as Auto
from .solvers._lyapunov import BartelsStewart as BartelsStewart
from .solvers._lyapunov import Kronecker as Kronecker
from .solvers._lyapunov import LyapunovSolver as LyapunovSolver
from .solvers._lyapunov import DEFAULT_SOLVER as DEFAULT_SOLVER
from .solvers._lyapunov import Modal as Modal
from .solvers._lyapunov import solve_continuous_lyapunov as solve_continuous_lyapunov
from .outputs._metrics import ISOWeightedRMS as ISOWeightedRMS
from .outputs._metrics import ModalTable as ModalTable
from .outputs._metrics import PSD_METRICS as PSD_METRICS
from .outputs._metrics import WheelLoad as WheelLoad
from .outputs._metrics import absorbed_power as absorbed_power
from .outputs._metrics import comfort_reaction as comfort_reaction
from .outputs._metrics import dynamic_wheel_load_rows as dynamic_wheel_load_rows
from .outputs._metrics import iso_weighted_rms as iso_weighted_rms
from .outputs._metrics import metric_psd as metric_psd
from .outputs._metrics import metric_psd_one_sided_hz as metric_psd_one_sided_hz
from .outputs._metrics import modal_analysis as modal_analysis
from .model._exponential import ExponentialTerrain as ExponentialTerrain
from .io import load_terrain as load_terrain
from .io import TerrainFileError as TerrainFileError
from .io import VehicleFileError as VehicleFileError
from .io import load_vehicle as load_vehicle
from .io import save_terrain as save_terrain
from .model._profile_fit import ProfileFit as ProfileFit
from .model._profile_fit import fit_profile as fit_profile
from .model._static import ModeProperties as ModeProperties
from .model._static import StaticEquilibrium as StaticEquilibrium
from .model._static import mode_properties as mode_properties
from .model._static import static_equilibrium as static_equilibrium
from .analysis._diagnostics import plausibility_warnings as plausibility_warnings
from .model._iso8608 import ISO_CLASSES as ISO_CLASSES
from .model._iso8608 import ISO8608Terrain as ISO8608Terrain
from .model._iso8608 import iso_class_of as iso_class_of
from .analysis._mobility import MobilityCurve as MobilityCurve
from .analysis._mobility import RideLimitingSpeed as RideLimitingSpeed
from .analysis._mobility import mobility_curve as mobility_curve
from .analysis._mobility import ride_limiting_speed as ride_limiting_speed
from .analysis._mobility import terrain_roughness as terrain_roughness
from .outputs._metrics import rms_station_acceleration as rms_station_acceleration
from .outputs._metrics import rms_suspension_deflection as rms_suspension_deflection
from .outputs._metrics import rms_wheel_acceleration as rms_wheel_acceleration
from .outputs._metrics import station_acceleration_rows as station_acceleration_rows
from .outputs._metrics import suspension_deflection_rows as suspension_deflection_rows
from .outputs._metrics import travel_exceedance_probability as travel_exceedance_probability
from .outputs._metrics import wheel_acceleration_rows as wheel_acceleration_rows
from .outputs._metrics import wheel_load as wheel_load
from .outputs._ride_response import RideResponse as RideResponse
from .outputs._ride_response import ride_response as ride_response
from .verify._montecarlo import MonteCarloEstimate as MonteCarloEstimate
from .verify._montecarlo import TimeHistory as TimeHistory
from .verify._montecarlo import monte_carlo_rms as monte_carlo_rms
from .verify._montecarlo import simulate_time_history as simulate_time_history
from .outputs._response import HullAccelerations as HullAccelerations
from .outputs._response import rms_hull_accelerations as rms_hull_accelerations
from .outputs._response import rms_outputs as rms_outputs
from .analysis._sensitivity import Sensitivities as Sensitivities
from .analysis._sensitivity import sensitivities as sensitivities
from .report._sensitivity import sensitivity_report_markdown as sensitivity_report_markdown
from .report._sensitivity import summary_sentences as summary_sentences
from .model._system import StateSpace as StateSpace
from .model._system import augmented_system as augmented_system
from .model._system import hull_acceleration_rows as hull_acceleration_rows
from .model._system import mass_damping_stiffness as mass_damping_stiffness
from .model._system import state_labels as state_labels
from .model._system import static_wheel_loads as static_wheel_loads
from .model._system import vehicle_state_space as vehicle_state_space
from .model._terrain import Terrain as Terrain
from .analysis.tuning import MissionProfile as MissionProfile
from .analysis.tuning import TuningProblem as TuningProblem
from .analysis.tuning import TuningResult as TuningResult
from .analysis.tuning import tune as tune
from .analysis.tuning import ISO_SEAT_PITCH_FACTOR as ISO_SEAT_PITCH_FACTOR
from .analysis.tuning import ParetoCurve as ParetoCurve
from .analysis.tuning import pareto_curve as pareto_curve
from .model._terrain import paper_terrain as paper_terrain
from .model._vehicle import VEHICLE_FIELDS as VEHICLE_FIELDS
from .model._vehicle import Vehicle as Vehicle
from .model._vehicle import paper_vehicle as paper_vehicle

from .model._system import LinearSystem as LinearSystem
from .model._system import linear_system as linear_system
from .model._terrain import TerrainModel as TerrainModel
from .outputs._metrics import ride_metric as ride_metric
from .outputs._metrics import ride_metrics as ride_metrics
from .outputs._registry import OUTPUTS as OUTPUTS
from .outputs._registry import OutputSpec as OutputSpec
from .outputs._registry import get_output as get_output
from .outputs._registry import register_output as register_output
from .outputs._registry import unregister_output as unregister_output
from .outputs._registry import pitch_acceleration_row as pitch_acceleration_row
from .outputs._registry import resolve_stations as resolve_stations
from .analysis._paper_study import PaperStudy as PaperStudy
from .analysis._paper_study import paper_study as paper_study
from .analysis._sensitivity import RankedParameter as RankedParameter
from .analysis._sensitivity import jacobian_rows as jacobian_rows
from .analysis._sensitivity import rank_parameters as rank_parameters
from .analysis._sensitivity import top_parameters as top_parameters
from .analysis.tuning import ConstraintReport as ConstraintReport
from .analysis.tuning import ConstraintStatus as ConstraintStatus
from .analysis.tuning import StepInfo as StepInfo
from .analysis.tuning import TuningHistory as TuningHistory
from .analysis.tuning import TuningMetrics as TuningMetrics
from .report._paper_study import claims_headline as claims_headline
from .report._paper_study import paper_study_report as paper_study_report
from . import _compat as _compat

_compat.install(__name__)

__version__ = "0.1.0"
