"""Specific resistance (cost of transport) of a pronking orbit: the paper's estimate and the
physical figure, from one sampled period (:mod:`studies.analysis.robot_cycle`).

The paper (eq. ``specific``):  sigma = P / (mu_r g v),  v the average fore-aft speed.

**The paper's estimate of P** (Appendix B), computed exactly as it is defined:

* eq. ``eq1``, the "single-spoked wheel": P_mech = 2 tau_bar Theta_dot, where
  tau_bar = K_tau sum_limbs I_avg,i  with I_avg,i = (I_i,0 + I_i,1)/2 the average of the limb's two
  hip-motor currents per time step, time-averaged over the period; Theta_dot = v / chi_bar with
  chi_bar the average limb extension during stance.  (2 K_tau I_avg is the hip torque about the
  leg's axle: in our motor convention the extension currents cancel in I_0 + I_1.)  The sign of
  tau_bar depends on the direction of travel; |tau_bar| is used.
* eq. ``pwr_heat``: P_heat = sum_limbs (I_bar_m1^2 R + I_bar_m2^2 R) / 2 - the *time-averaged*
  currents of motor one and motor two of each limb, squared, halved, as the appendix writes it.

**The physical figure** beside it, from the same actuator model: P = sum over every motor of
mean(I^2) R (Joule heat) + the mean positive part of the joints' mechanical power tau . v
(positive work; negative work is taken as lost, not regenerated).  Also the battery power
mean(sum V d I), which includes regeneration.  Squaring a time average instead of averaging the
square underestimates Joule heat whenever the current changes sign or size over a cycle (here:
every stance/flight cycle), so the two figures are expected to differ, and by how much is
reported.

A vertical pronk has v ~ 0: sigma is then undefined (reported as None with the reason).

Check: on a periodic orbit the joints' net work per hop, T mean(tau . v), equals the kinetic
energy the plastic touchdowns take (the pinned toes do no work; potential and kinetic energy
return to their values).  Both numbers are reported (``net_joint_work_per_hop_J``,
``impact_loss_per_hop_J``) and their relative difference, ``energy_balance_rel_err``, with
``energy_balance_closes`` = it is below :data:`ENERGY_BALANCE_REL`, so the sampled powers are
checked on every orbit. Measured (Dec 2026) with 200 samples per segment: 4.7e-4 on the pinned
vertical orbit, 8e-5 to 5.5e-4 over the stored anchor study's gains, all quadrature error (800
samples: 4.9e-6; ``tests/minitaur/test_pinned_orbit_regression.py``). On a ground whose toes do
work (sliding toes dissipate, compliant ones store energy) the balance has further terms and the
flag says only that these two numbers differ.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from robots.minitaur.actuators import actuator_from_parameters
from studies.analysis.robot_cycle import OrbitSamples, time_average

#: m/s; below this average forward speed sigma is not computed (a vertical pronk drifts ~mm/hop).
MIN_SPEED = 0.02
#: |net joint work - impact loss| / impact loss above which a sampled orbit's energy balance is
#: flagged as not closing (the quadrature of 200 samples per segment leaves up to 5.5e-4).
ENERGY_BALANCE_REL = 1e-3


def energetics(samples: OrbitSamples, params: Mapping[str, float], robot) -> dict:
    """Powers [W], speed [m/s] and specific resistances of one sampled orbit period.

    ``robot`` is the model's ``details`` (the Minitaur hybrid: its parameters give K_tau, R, g).
    """
    act = actuator_from_parameters(robot.params)
    kt, res = act.torque_constant_Nm_per_A, act.resistance_ohm
    g = robot.params.gravity_m_s2
    mu_r = float(params["robot_mass"])
    mass = float(robot.params.total_mass_kg)
    speed = samples.forward_per_hop / samples.period
    legs = samples.legs

    # the paper's estimate
    stance_ext = np.concatenate([samples.extension[l][samples.in_stance[l]] for l in legs])
    chi_bar = float(np.mean(stance_ext)) if stance_ext.size else float("nan")
    hip_current = sum(0.5 * (samples.currents[l][:, 0] + samples.currents[l][:, 1]) for l in legs)
    tau_bar = kt * time_average(samples, hip_current)
    theta_dot = speed / chi_bar
    p_mech_paper = 2.0 * abs(tau_bar) * abs(theta_dot)
    mean_i = {l: (time_average(samples, samples.currents[l][:, 0]), time_average(samples, samples.currents[l][:, 1]))
              for l in legs}
    p_heat_paper = sum((i0**2 * res + i1**2 * res) / 2.0 for i0, i1 in mean_i.values())
    # the physical figure
    p_joule = time_average(samples, samples.joule_heat)
    p_positive = time_average(samples, np.maximum(samples.mechanical_power, 0.0))
    p_net_mech = time_average(samples, samples.mechanical_power)
    p_battery = time_average(samples, samples.electrical_power)

    out = {
        "fore_aft_speed_m_s": speed, "period_s": samples.period, "forward_per_hop_m": samples.forward_per_hop,
        "chi_bar_stance_m": chi_bar, "tau_bar_Nm": tau_bar, "wheel_rate_rad_s": theta_dot,
        "paper_mechanical_power_W": p_mech_paper, "paper_heat_power_W": p_heat_paper,
        "paper_power_W": p_mech_paper + p_heat_paper,
        "joule_power_W": p_joule, "positive_mechanical_power_W": p_positive,
        "net_mechanical_power_W": p_net_mech, "physical_power_W": p_joule + p_positive,
        "battery_power_W": p_battery,
        "mean_motor_currents_A": {l: list(v) for l, v in mean_i.items()},
        "rms_motor_currents_A": {l: [math.sqrt(time_average(samples, samples.currents[l][:, k] ** 2)) for k in (0, 1)]
                                 for l in legs},
        "heat_ratio_physical_over_paper": p_joule / p_heat_paper if p_heat_paper > 0 else None,
        # energy balance of a periodic orbit: the joints' net work = the kinetic energy the impacts take
        "net_joint_work_per_hop_J": p_net_mech * samples.period,
        "impact_loss_per_hop_J": float(sum(samples.impact_losses_J)),
        "mu_r_kg": mu_r, "model_mass_kg": mass,
    }
    balance = _balance(out["net_joint_work_per_hop_J"], out["impact_loss_per_hop_J"])
    out["energy_balance_rel_err"] = balance
    out["energy_balance_closes"] = balance is not None and balance <= ENERGY_BALANCE_REL
    if abs(speed) < MIN_SPEED:
        out.update(sigma_paper=None, sigma_physical=None, sigma_battery=None,
                   sigma_note=f"|v| = {abs(speed):.3g} m/s < {MIN_SPEED} m/s: a vertical pronk; sigma undefined")
    else:
        weight_speed = mu_r * g * abs(speed)
        out.update(sigma_paper=out["paper_power_W"] / weight_speed,
                   sigma_physical=out["physical_power_W"] / weight_speed,
                   sigma_battery=p_battery / weight_speed)
    return out


def _balance(work_J: float, loss_J: float) -> float | None:
    """|work - loss| / loss, None where no energy is lost (the ratio means nothing there)."""
    return abs(work_J - loss_J) / loss_J if loss_J > 0 else None
