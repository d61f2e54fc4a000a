"""terrainest.filters: pure Bayesian inference over arrays (numpy, scipy, filterpy).

Imports no physics and no classifier. Discrete terrain filtering (`hmm_filter`,
`TerrainFilter`), the conversion of model outputs into robust log-likelihoods, a disturbance
observer, a Kalman filter over continuous terrain properties, and consistency checks that users
can call from their own pytest suites.
"""

from terrainest.filters.consistency import (
    ConsistencyResult,
    assert_distribution,
    assert_nees_consistent,
    assert_nis_consistent,
    brier_score,
    check_nees,
    check_nis,
    chi2_band,
    expected_calibration_error,
    log_loss,
    nees,
    nis,
)
from terrainest.filters.disturbance import DisturbanceFlags, DisturbanceObserver
from terrainest.filters.excursion import ExcursionDetector
from terrainest.filters.hmm import (
    HMMPosterior,
    ForwardStep,
    HMMSmoothed,
    check_transition_matrix,
    forward_step,
    fixed_lag_smoother,
    hmm_filter,
    hmm_smoother,
    map_index,
    p_stay,
    stationary_distribution,
    sticky_transition_matrix,
)
from terrainest.filters.likelihood import (
    combine_new_hypothesis,
    floor_loglik,
    measurement_loglik,
    novelty_loglik_ratio,
    posterior_to_loglik,
    temper,
)
from terrainest.filters.looks import (look_prior, new_loglik, predict_look_counts, predict_looks,
                                      urn_looks)
from terrainest.filters.properties import PropertyFilter, gaussian_mixture_moments
from terrainest.filters.terrain_filter import NEW, TerrainFilter
from terrainest.filters.fuse import (FusionFilter, FusionParams, FusionState, WindowMeasurement,
                                     WindowTerms, fuse_step, fuse_terms)
from terrainest.filters.change import (STATISTICS, ChangeDetector, CusumParams, CusumResult,
                                       CusumState, cusum, cusum_init, cusum_params, cusum_step,
                                       cusum_threshold)

__all__ = [
    "HMMPosterior", "HMMSmoothed", "hmm_filter", "hmm_smoother", "fixed_lag_smoother", "p_stay",
    "sticky_transition_matrix", "stationary_distribution", "check_transition_matrix", "map_index",
    "TerrainFilter", "NEW", "forward_step", "ForwardStep",
    "WindowMeasurement", "FusionParams", "FusionState", "WindowTerms", "fuse_terms", "fuse_step",
    "FusionFilter",
    "ChangeDetector", "cusum", "cusum_step", "cusum_init", "cusum_params", "cusum_threshold",
    "CusumParams", "CusumState", "CusumResult", "STATISTICS",
    "posterior_to_loglik", "novelty_loglik_ratio", "combine_new_hypothesis", "floor_loglik",
    "temper", "measurement_loglik",
    "DisturbanceObserver", "DisturbanceFlags", "ExcursionDetector",
    "look_prior", "predict_looks", "new_loglik", "predict_look_counts", "urn_looks",
    "PropertyFilter", "gaussian_mixture_moments",
    "nees", "nis", "chi2_band", "ConsistencyResult", "check_nees", "check_nis",
    "assert_nees_consistent", "assert_nis_consistent", "expected_calibration_error", "brier_score",
    "log_loss", "assert_distribution",
]
