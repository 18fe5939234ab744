"""Antenna gains: the TBS's 3GPP vertical pattern with electrical downtilt, and the HAPS."""

from __future__ import annotations

import numpy as np


def tbs_vertical_gain_dbi(depression_deg: np.ndarray, peak_gain_dbi: float, downtilt_deg: float,
                          beamwidth_deg: float, side_lobe_level_db: float) -> np.ndarray:
    """TBS gain towards a UAV, 3GPP TR 36.814 Table A.2.1.1-2 vertical pattern (omni in azimuth).

    ``G = G_max - min(12 ((theta - theta_tilt) / theta_3dB)^2, SLA_V)``, where ``theta`` is the
    depression angle of the UAV seen from the mast top (positive below the horizon). A UAV
    above the mast (negative ``theta``) sits far outside the down-tilted main lobe and gets
    the side-lobe floor ``G_max - SLA_V`` (e.g. 8 - 30 = -22 dBi), as aerial users do.

    :param depression_deg: angle below the mast's horizon [deg], any shape
    :param peak_gain_dbi: G_max [dBi]
    :param downtilt_deg: electrical downtilt theta_tilt [deg], positive = down
    :param beamwidth_deg: vertical half-power beamwidth theta_3dB [deg]
    :param side_lobe_level_db: side-lobe attenuation floor SLA_V [dB]
    :return: gain [dBi], same shape
    """
    x = (np.asarray(depression_deg, dtype=float) - downtilt_deg) / beamwidth_deg
    return peak_gain_dbi - np.minimum(12.0 * x * x, side_lobe_level_db)


def haps_gain_dbi(shape, antenna_gain_dbi: float) -> np.ndarray:
    """HAPS gain towards every UAV: one configurable constant [dBi] (the 1 x 1 km area is
    inside one HAPS beam: seen from 20 km it spans about 2.9 deg)."""
    return np.full(shape, float(antenna_gain_dbi))
