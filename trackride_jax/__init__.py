"""trackride_jax: exact, differentiable stationary ride response of tracked vehicles.

Importing the package switches JAX to float64 (``jax_enable_x64``); every public function
refuses to run if it is switched off again.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._batch import sharded_sweep_hull_accelerations as sharded_sweep_hull_accelerations
from ._batch import stack_vehicles as stack_vehicles
from ._batch import sweep_hull_accelerations as sweep_hull_accelerations
from ._batch import sweep_rms_outputs as sweep_rms_outputs
from ._batch import unstack_vehicles as unstack_vehicles
from ._covariance import check_stationary as check_stationary
from ._covariance import forcing_matrix as forcing_matrix
from ._covariance import stationary_covariance as stationary_covariance
from ._errors import Float64Required as Float64Required
from ._errors import InvalidParameterError as InvalidParameterError
from ._errors import ModalIllConditionedError as ModalIllConditionedError
from ._errors import NotStationaryError as NotStationaryError
from ._forcing import FORMULATIONS as FORMULATIONS
from ._frequency import frequency_domain_variance as frequency_domain_variance
from ._frequency import frequency_response as frequency_response
from ._frequency import output_psd as output_psd
from ._lyapunov import Auto as Auto
from ._lyapunov import BartelsStewart as BartelsStewart
from ._lyapunov import Kronecker as Kronecker
from ._lyapunov import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._lyapunov import Modal as Modal
from ._lyapunov import solve_continuous_lyapunov as solve_continuous_lyapunov
from ._metrics import ISOWeightedRMS as ISOWeightedRMS
from ._metrics import ModalTable as ModalTable
from ._metrics import PSD_METRICS as PSD_METRICS
from ._metrics import RideLimitingSpeed as RideLimitingSpeed
from ._metrics import WheelLoad as WheelLoad
from ._metrics import absorbed_power as absorbed_power
from ._metrics import comfort_reaction as comfort_reaction
from ._metrics import dynamic_wheel_load_rows as dynamic_wheel_load_rows
from ._metrics import iso_weighted_rms as iso_weighted_rms
from ._metrics import metric_psd as metric_psd
from ._metrics import modal_analysis as modal_analysis
from ._metrics import ride_limiting_speed as ride_limiting_speed
from ._metrics import rms_station_acceleration as rms_station_acceleration
from ._metrics import rms_suspension_deflection as rms_suspension_deflection
from ._metrics import rms_wheel_acceleration as rms_wheel_acceleration
from ._metrics import station_acceleration_rows as station_acceleration_rows
from ._metrics import suspension_deflection_rows as suspension_deflection_rows
from ._metrics import travel_exceedance_probability as travel_exceedance_probability
from ._metrics import wheel_acceleration_rows as wheel_acceleration_rows
from ._metrics import wheel_load as wheel_load
from ._montecarlo import MonteCarloEstimate as MonteCarloEstimate
from ._montecarlo import TimeHistory as TimeHistory
from ._montecarlo import monte_carlo_rms as monte_carlo_rms
from ._montecarlo import simulate_time_history as simulate_time_history
from ._response import HullAccelerations as HullAccelerations
from ._response import rms_hull_accelerations as rms_hull_accelerations
from ._response import rms_outputs as rms_outputs
from ._sensitivity import Sensitivities as Sensitivities
from ._sensitivity import sensitivities as sensitivities
from ._sensitivity import sensitivity_report_markdown as sensitivity_report_markdown
from ._sensitivity import summary_sentences as summary_sentences
from ._statespace import StateSpace as StateSpace
from ._statespace import augmented_system as augmented_system
from ._statespace import hull_acceleration_rows as hull_acceleration_rows
from ._statespace import mass_damping_stiffness as mass_damping_stiffness
from ._statespace import state_labels as state_labels
from ._statespace import static_wheel_loads as static_wheel_loads
from ._statespace import vehicle_state_space as vehicle_state_space
from ._terrain import Terrain as Terrain
from ._tuning import MissionProfile as MissionProfile
from ._tuning import TuningProblem as TuningProblem
from ._tuning import TuningResult as TuningResult
from ._tuning import tune as tune
from ._terrain import paper_terrain as paper_terrain
from ._vehicle import VEHICLE_FIELDS as VEHICLE_FIELDS
from ._vehicle import Vehicle as Vehicle
from ._vehicle import paper_vehicle as paper_vehicle

__version__ = "0.1.0"
